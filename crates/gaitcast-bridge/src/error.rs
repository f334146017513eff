//! The bridge's error type: one enum for the zenoh layer, the suit node and the suit program;
//! key-file and bundle-building errors come from `gaitcast-bundle` unchanged.

use std::path::PathBuf;

use gaitcast_bundle::{BundleError, Rejection};

pub type Result<T, E = BridgeError> = std::result::Result<T, E>;

#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// A file that could not be read or written (key, model folder, suit state, settings), a
    /// trust store without keys, or a bundle that could not be built.
    #[error(transparent)]
    Bundle(#[from] BundleError),
    /// A bundle that failed verification.
    #[error("bundle rejected ({}): {}", .0.code(), .0)]
    Rejected(Rejection),
    #[error("model: {0}")]
    Model(#[from] gaitcast_models::ModelError),
    #[error("suit pipeline: {0}")]
    Suit(#[from] gaitcast_suit::SuitError),
    /// A recorded dataset the suit replays.
    #[error(transparent)]
    Data(#[from] gaitcast_data::DataError),
    /// A setting of the suit program that cannot be used as given.
    #[error("{0}")]
    Usage(String),
    /// zenoh refused a configuration value or an operation.
    #[error("zenoh: cannot {what}: {message}")]
    Zenoh { what: String, message: String },
    #[error("network configuration: {0}")]
    Config(String),
    /// A device name that breaks the one rule.
    #[error(transparent)]
    Device(#[from] gaitcast_layout::InvalidDeviceName),
    #[error("{what}: {message}")]
    Message { what: String, message: String },
}

impl BridgeError {
    pub(crate) fn io(
        path: impl Into<PathBuf>,
        what: &'static str,
    ) -> impl FnOnce(std::io::Error) -> Self {
        let io = BundleError::io(path, what);
        move |source| Self::Bundle(io(source))
    }

    pub(crate) fn zenoh(what: impl Into<String>) -> impl FnOnce(zenoh::Error) -> Self {
        let what = what.into();
        move |e| Self::Zenoh {
            what,
            message: e.to_string(),
        }
    }
}
