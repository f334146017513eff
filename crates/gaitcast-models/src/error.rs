//! The one error type of the models crate.
//!
//! Every variant says what was asked and what was found, so a caller (the runner, the suit, the
//! CLI) can report it without a debugger. Errors of the layers below (I/O, JSON, burn's records,
//! the data crate, the metrics) are wrapped with the path or the step they came from.

use std::path::PathBuf;

/// Errors raised while configuring, training, running, saving or loading a model.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// A configuration value is out of range or inconsistent.
    #[error("invalid configuration: {0}")]
    Config(String),
    /// The input does not match what the model expects (features, lengths, shapes).
    #[error("input mismatch: {0}")]
    Input(String),
    /// Training could not proceed (no targets, a non-finite loss, no data).
    #[error("training: {0}")]
    Training(String),
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A JSON file could not be parsed or written.
    #[error("{path}: json: {source}")]
    Json {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
    /// burn could not save or apply a weight record.
    #[error("{path}: weights: {message}")]
    Record { path: PathBuf, message: String },
    /// An artifact folder is incomplete or names something this build does not know.
    #[error("{path}: {message}")]
    Artifact { path: PathBuf, message: String },
    /// The data layer refused (for instance an impossible validation hold-out).
    #[error(transparent)]
    Data(#[from] gaitcast_data::DataError),
    /// The Random Forest refused its input, its parameters or its stored trees.
    #[error("random forest: {0}")]
    Forest(#[from] crate::forest::ForestError),
    /// A metric could not be computed.
    #[error("metric: {0}")]
    Eval(#[from] gaitcast_eval::EvalError),
}

impl ModelError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
        }
    }

    pub(crate) fn json(path: impl Into<PathBuf>, source: serde_json::Error) -> Self {
        Self::Json {
            path: path.into(),
            source,
        }
    }
}

/// Result alias of the crate.
pub type Result<T, E = ModelError> = std::result::Result<T, E>;
