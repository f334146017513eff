//! The one error type of the registry: every variant names what failed and where (the registry
//! file, the run folder, the SQL text), so a message read in a terminal can be acted on.

use std::path::PathBuf;

/// Everything the registry can fail at.
///
/// DuckDB's own messages are carried as text (not as `duckdb::Error`), so that DuckDB types stay
/// out of this crate's public API: only this crate links DuckDB.
#[derive(Debug, thiserror::Error)]
pub enum RegistryError {
    /// Another process holds DuckDB's write lock on the catalog.
    #[error(
        "registry {path}: the catalog is locked by another process ({detail}). DuckDB allows one \
         writing process: workers write Parquet and one process updates the catalog; wait for \
         it to finish, or rebuild a snapshot with `Registry::snapshot`"
    )]
    Locked {
        /// The catalog file.
        path: PathBuf,
        /// DuckDB's message, which names the holding process.
        detail: String,
    },

    /// This process already holds the catalog open in a way that conflicts with the request
    /// (two DuckDB instances on one file in one process would corrupt it).
    #[error("registry {path}: already open in this process ({held}); use that `Registry`")]
    AlreadyOpen {
        /// The catalog file.
        path: PathBuf,
        /// How the existing handle holds it: "for writing" or "read-only".
        held: &'static str,
    },

    /// A read-only open found no catalog file.
    #[error("registry {path}: no catalog here (open it for writing once, or rebuild it)")]
    NoCatalog {
        /// The catalog file that was expected.
        path: PathBuf,
    },

    /// A write was asked of a registry opened read-only or as a snapshot.
    #[error("registry {path}: cannot {what}: this handle is {access}")]
    ReadOnly {
        /// The catalog file.
        path: PathBuf,
        /// The write that was refused.
        what: String,
        /// How the handle was opened.
        access: &'static str,
    },

    /// The catalog was written by a different version of its schema.
    #[error(
        "registry {path}: catalog schema version {found}, this build expects {expected}; \
         rebuild the catalog from the run folders (`Registry::rebuild`)"
    )]
    SchemaVersion {
        /// The catalog file.
        path: PathBuf,
        /// The version recorded in the file.
        found: String,
        /// The version this build writes.
        expected: u32,
    },

    /// A read-only open found a catalog that only a writable open can bring up to date.
    #[error(
        "registry {path}: {reason}; open it once for writing (`gaitcast registry index`) and read \
         it again"
    )]
    NeedsWriter {
        /// The catalog file.
        path: PathBuf,
        /// What is out of date.
        reason: String,
    },

    /// DuckDB failed at one of the registry's own statements.
    #[error("registry {path}: {what}: {message}")]
    Db {
        /// The catalog file (or `:memory:` for a snapshot).
        path: PathBuf,
        /// What the registry was doing.
        what: String,
        /// DuckDB's message.
        message: String,
    },

    /// A user query failed; nothing was changed.
    #[error("query failed: {message}\n  query: {sql}")]
    Query {
        /// The SQL as given.
        sql: String,
        /// DuckDB's message (or why the registry refused the statement).
        message: String,
    },

    /// A file or folder could not be read or written.
    #[error("{path}: {what}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What was being done.
        what: &'static str,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },

    /// A `run.json` is not valid JSON of the expected shape.
    #[error("{path}: not a valid run.json: {source}")]
    RunJson {
        /// The `run.json` file.
        path: PathBuf,
        /// serde's message, with line and column.
        #[source]
        source: serde_json::Error,
    },

    /// A run folder breaks the on-disk contract.
    #[error("{path}: {reason}")]
    InvalidRun {
        /// The run folder or file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },

    /// A complete run folder holds a Parquet file that cannot be read (torn by a crash, or
    /// damaged on disk): the folder was moved aside so the views never read it and the next
    /// `run` recomputes it.
    #[error(
        "run {run_id}: {file} is damaged ({detail}); moved aside to {aside}, the next `gaitcast run` recomputes it"
    )]
    DamagedRun {
        /// The run's id.
        run_id: String,
        /// The damaged file.
        file: PathBuf,
        /// The Parquet reader's message.
        detail: String,
        /// Where the folder is now (a dot-name, outside the views and the done runs).
        aside: PathBuf,
    },

    /// A line of the deployment log is not a deployment record.
    #[error("{path}: line {line}: not a deployment record: {source}")]
    DeploymentLog {
        /// The `deployments.jsonl` file.
        path: PathBuf,
        /// The 1-based line number.
        line: usize,
        /// serde's message.
        #[source]
        source: serde_json::Error,
    },

    /// A line of the alias log is not an alias change.
    #[error("{path}: line {line}: not an alias change: {source}")]
    AliasLog {
        /// The `aliases.jsonl` file.
        path: PathBuf,
        /// The 1-based line number.
        line: usize,
        /// serde's message.
        #[source]
        source: serde_json::Error,
    },

    /// A line of an experiment's history (`experiments/<name>.history.jsonl`) that does not
    /// parse (other than a torn last line, which is left out).
    #[error("{path}: line {line} is not an experiment version: {source}")]
    History {
        path: PathBuf,
        /// The 1-based line number.
        line: usize,
        #[source]
        source: serde_json::Error,
    },

    /// A committed declaration file that no longer holds, line for line, what the registry's
    /// copy recorded: declarations are only ever appended.
    #[error(
        "{path}: line {line} differs from (or is missing beside) the declaration the registry recorded in {copy}; declarations are append-only: restore the file (git checkout) and declare again"
    )]
    DeclarationsRewritten {
        path: PathBuf,
        /// The 1-based line number.
        line: usize,
        copy: PathBuf,
    },

    /// A file of the registry's own that does not hold what it must.
    #[error("{what}: {message}")]
    Invalid { what: String, message: String },

    /// An id or name (run, model, experiment, device) that is not a safe path segment.
    #[error("{what} {value:?}: {reason}")]
    InvalidId {
        /// Which kind of id (`run id`, `model id`, `experiment name`, `device name`).
        what: &'static str,
        /// The value as given.
        value: String,
        /// Why it is refused.
        reason: &'static str,
    },

    /// A model reference (`id`, id prefix, `experiment:model`, `best`) matches no model.
    #[error("no model matches {reference:?} in the registry: {detail}")]
    NoModel {
        /// The reference as given.
        reference: String,
        /// What was looked for, and where to look.
        detail: String,
    },

    /// An id prefix matches more than one model.
    #[error("{reference:?} matches {} models: {}", matches.len(), matches.join(", "))]
    AmbiguousModel {
        /// The prefix as given.
        reference: String,
        /// Every model id it matches, in order.
        matches: Vec<String>,
    },

    /// δ was asked of an experiment that has no macro AUROC per offset for the model.
    #[error(
        "experiment {experiment:?} has no macro AUROC per target offset{} in the registry, so \
         it gives no δ: run it first", model.as_deref().map(|m| format!(" for model {m:?}")).unwrap_or_default()
    )]
    NoDelta {
        /// The experiment asked.
        experiment: String,
        /// The model asked, if one was.
        model: Option<String>,
    },

    /// The catalog's row for a model has no artifact path.
    #[error("registry {path}: model {model_id} has no artifact path in the catalog; rebuild it")]
    NoModelPath {
        /// The catalog file.
        path: PathBuf,
        /// The model.
        model_id: String,
    },

    /// A suit has no earlier model to roll back to.
    #[error("suit {suit:?} {reason}")]
    NoRollback {
        /// The suit.
        suit: String,
        /// Why there is nothing to roll back to.
        reason: String,
    },
}

impl From<gaitcast_layout::LayoutError> for RegistryError {
    fn from(error: gaitcast_layout::LayoutError) -> Self {
        Self::Io {
            path: error.path,
            what: error.what,
            source: error.source,
        }
    }
}

impl From<std::convert::Infallible> for RegistryError {
    fn from(never: std::convert::Infallible) -> Self {
        match never {}
    }
}

/// The registry's result type.
pub type Result<T, E = RegistryError> = std::result::Result<T, E>;
