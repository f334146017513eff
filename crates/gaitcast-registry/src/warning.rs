//! What the registry met and worked around without failing. The library prints nothing: a
//! [`Registry`] keeps its warnings ([`Registry::warnings`], [`Registry::take_warnings`]) and
//! [`crate::append_deployment`] returns its own, and the program decides where they go (the CLI
//! prints each on stderr, as its `Display` words it).

use std::fmt;
use std::path::PathBuf;

use crate::error::RegistryError;
use crate::open::Registry;

/// Something the registry worked around: the operation went on, but a person should know.
///
/// `Display` is the line a program shows, its source first (`registry: …`, or `warning: …`
/// for the deployment log).
#[derive(Clone, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum RegistryWarning {
    /// A read-only open of a catalog written before the result tables (schema 1): it answers
    /// from temporary views over the run folders' files, slowly, until one writable open
    /// upgrades it.
    LegacyCatalog {
        /// The catalog file.
        db: PathBuf,
        /// The schema version it holds.
        schema: String,
    },
    /// A run folder with a Parquet file that does not read was moved aside and forgotten (what
    /// [`RegistryError::DamagedRun`] says): the next `gaitcast run` recomputes it.
    DamagedRun {
        /// The run's id.
        run_id: String,
        /// The damaged file.
        file: PathBuf,
        /// The reader's message.
        detail: String,
        /// Where the folder is now.
        aside: PathBuf,
    },
    /// The deployment log's last line lacks its newline: an append a crash cut short, never
    /// durably recorded, so it is ignored.
    TornDeploymentLine {
        /// The `deployments.jsonl` file (or `aliases.jsonl`: the alias log's torn tail says
        /// the same).
        path: PathBuf,
        /// The line's number (from 1).
        line: usize,
    },
}

impl RegistryWarning {
    /// The warning for a run moved aside; `None` for any other error.
    pub(crate) fn damaged(error: &RegistryError) -> Option<Self> {
        match error {
            RegistryError::DamagedRun {
                run_id,
                file,
                detail,
                aside,
            } => Some(Self::DamagedRun {
                run_id: run_id.clone(),
                file: file.clone(),
                detail: detail.clone(),
                aside: aside.clone(),
            }),
            _ => None,
        }
    }
}

impl fmt::Display for RegistryWarning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::LegacyCatalog { db, schema } => write!(
                f,
                "registry: {} was written before the result tables (schema {schema}): it \
                 answers from the run folders' files, slowly; one writable open (`gaitcast \
                 registry index`) upgrades it",
                db.display()
            ),
            Self::DamagedRun {
                run_id,
                file,
                detail,
                aside,
            } => {
                // The error's own words, so that the warning and the error never drift apart.
                let error = RegistryError::DamagedRun {
                    run_id: run_id.clone(),
                    file: file.clone(),
                    detail: detail.clone(),
                    aside: aside.clone(),
                };
                write!(f, "registry: {error}")
            }
            Self::TornDeploymentLine { path, line } => write!(
                f,
                "warning: {}: line {line} was cut mid-write (no newline) and is ignored",
                path.display()
            ),
        }
    }
}

impl Registry {
    /// The warnings this handle has gathered since it was opened (or since the last
    /// [`take_warnings`](Self::take_warnings)), oldest first: those of the open itself (a
    /// legacy catalog read slowly, damaged runs moved aside while the tables were filled, a
    /// torn last line of the deployment log) and of the writes since.
    pub fn warnings(&self) -> &[RegistryWarning] {
        &self.warnings
    }

    /// Hands over the warnings gathered so far and forgets them, so that a long-lived handle
    /// says each once.
    pub fn take_warnings(&mut self) -> Vec<RegistryWarning> {
        std::mem::take(&mut self.warnings)
    }
}
