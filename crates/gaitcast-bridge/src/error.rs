//! The bridge's error type: one enum for key files, bundles, the zenoh layer and the suit node.

use std::path::PathBuf;

use crate::bundle::Rejection;

pub type Result<T, E = BridgeError> = std::result::Result<T, E>;

#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    #[error("{path}: cannot {what}: {source}")]
    Io {
        path: PathBuf,
        what: &'static str,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Key { path: PathBuf, message: String },
    /// A bundle that could not be built (the model folder is incomplete, …).
    #[error("building the bundle of {model}: {message}")]
    Build { model: String, message: String },
    /// A bundle that failed verification.
    #[error("bundle rejected ({}): {}", .0.code(), .0)]
    Rejected(Rejection),
    #[error("model: {0}")]
    Model(#[from] gaitcast_models::ModelError),
    #[error("suit pipeline: {0}")]
    Suit(#[from] gaitcast_suit::SuitError),
    /// zenoh refused a configuration value or an operation.
    #[error("zenoh: cannot {what}: {message}")]
    Zenoh { what: String, message: String },
    #[error("network configuration: {0}")]
    Config(String),
    #[error("{what}: {message}")]
    Message { what: String, message: String },
}

impl BridgeError {
    pub(crate) fn io(
        path: impl Into<PathBuf>,
        what: &'static str,
    ) -> impl FnOnce(std::io::Error) -> Self {
        let path = path.into();
        move |source| Self::Io { path, what, source }
    }

    pub(crate) fn zenoh(what: impl Into<String>) -> impl FnOnce(zenoh::Error) -> Self {
        let what = what.into();
        move |e| Self::Zenoh {
            what,
            message: e.to_string(),
        }
    }
}
