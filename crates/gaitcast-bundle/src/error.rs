//! The bundle crate's error: key files, trust stores and building a bundle.
//!
//! It sits at the bottom of the crate and imports nothing from it, so `keys` and `bundle` both
//! use it without importing each other's errors. A bundle that fails verification is not an
//! error of this kind but a [`Rejection`](crate::bundle::Rejection), which the suit reports in
//! its ack and keeps serving what it served.

use std::path::PathBuf;

pub type Result<T, E = BundleError> = std::result::Result<T, E>;

#[derive(Debug, thiserror::Error)]
pub enum BundleError {
    #[error("{path}: cannot {what}: {source}")]
    Io {
        path: PathBuf,
        what: &'static str,
        #[source]
        source: std::io::Error,
    },
    /// A key file that is missing, damaged or in the way.
    #[error("{path}: {message}")]
    Key { path: PathBuf, message: String },
    /// A TLS certificate or its key that is missing, damaged or in the way, or that could
    /// not be made.
    #[error("{path}: {message}")]
    Certificate { path: PathBuf, message: String },
    /// A trust store without any key.
    #[error("no trusted public key: give at least one `.pub` file (gaitcast keys generate)")]
    NoTrustedKey,
    /// A bundle that could not be built (the model folder is incomplete, …).
    #[error("building the bundle of {model}: {message}")]
    Build { model: String, message: String },
    #[error("model: {0}")]
    Model(#[from] gaitcast_models::ModelError),
    /// A file of the layout that could not be committed.
    #[error(transparent)]
    Layout(#[from] gaitcast_layout::LayoutError),
    /// A device name that breaks the one rule.
    #[error(transparent)]
    Device(#[from] gaitcast_layout::InvalidDeviceName),
}

impl BundleError {
    /// Turns an I/O error on `path` while doing `what` into an [`Io`](Self::Io) error.
    pub fn io(path: impl Into<PathBuf>, what: &'static str) -> impl FnOnce(std::io::Error) -> Self {
        let path = path.into();
        move |source| Self::Io { path, what, source }
    }
}
