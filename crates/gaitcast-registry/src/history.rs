//! The append-only history of every experiment's versions. The `experiments` row (and the spec
//! copy beside it) is the experiment's *current* spec and is replaced when the spec changes;
//! the history keeps every distinct spec text the registry was given under that name, with the
//! time it was first recorded, and is never rewritten: a line is only ever appended, when the
//! spec's SHA-256 differs from the last version's. So what a spec declared, and when, survives
//! later edits (a `compare:` block added after results exist is a later version).
//!
//! The file `experiments/<name>.history.jsonl` is the source of truth (a rebuild loads it into
//! the `experiment_versions` table); one JSON object per line.

use std::path::Path;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::error::{RegistryError, Result};

/// One version of an experiment's spec.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExperimentVersion {
    pub experiment: String,
    /// 1 for the first version recorded, then 2, 3, …
    pub version: i64,
    /// SHA-256 (hex) of the spec text.
    pub spec_sha256: String,
    /// When this version was first recorded (RFC 3339, UTC).
    pub recorded_at: String,
    /// Where the spec was read from when it was recorded.
    pub spec_path: Option<String>,
    pub spec_yaml: String,
}

/// SHA-256 (hex) of a spec text.
pub fn spec_sha256(yaml: &str) -> String {
    hex::encode(Sha256::digest(yaml.as_bytes()))
}

/// Every version in the history file at `path`, oldest first; none when there is no file. A
/// torn last line (a write cut short) is left out; any other bad line is an error naming it.
pub fn read(path: &Path) -> Result<Vec<ExperimentVersion>> {
    read_lines(path, "read an experiment's history")
}

/// The JSON lines of an append-only file (history, declarations), oldest first; none when
/// there is no file; a torn last line is left out, any other bad line is an error naming it.
pub(crate) fn read_lines<T: serde::de::DeserializeOwned>(
    path: &Path,
    what: &'static str,
) -> Result<Vec<T>> {
    let text = match std::fs::read_to_string(path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(source) => {
            return Err(RegistryError::Io {
                path: path.to_path_buf(),
                what,
                source,
            });
        }
    };
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    let mut out = Vec::with_capacity(lines.len());
    for (i, line) in lines.iter().enumerate() {
        match serde_json::from_str::<T>(line) {
            Ok(v) => out.push(v),
            // The last line of a write cut short: not a version yet.
            Err(_) if i + 1 == lines.len() && !text.ends_with('\n') => {}
            Err(source) => {
                return Err(RegistryError::History {
                    path: path.to_path_buf(),
                    line: i + 1,
                    source,
                });
            }
        }
    }
    Ok(out)
}

/// Appends `yaml` to the history at `path` as the next version, unless it is the last version's
/// text already; returns the version appended.
pub fn append_if_new(
    path: &Path,
    experiment: &str,
    spec_path: Option<&str>,
    yaml: &str,
    at: &str,
) -> Result<Option<ExperimentVersion>> {
    let versions = read(path)?;
    let sha = spec_sha256(yaml);
    if versions.last().is_some_and(|v| v.spec_sha256 == sha) {
        return Ok(None);
    }
    let version = ExperimentVersion {
        experiment: experiment.to_owned(),
        version: versions.last().map_or(1, |v| v.version + 1),
        spec_sha256: sha,
        recorded_at: at.to_owned(),
        spec_path: spec_path.map(str::to_owned),
        spec_yaml: yaml.to_owned(),
    };
    let line = serde_json::to_string(&version).map_err(|source| RegistryError::History {
        path: path.to_path_buf(),
        line: versions.len() + 1,
        source,
    })?;
    gaitcast_layout::fs::append_line(path, &line)?;
    Ok(Some(version))
}
