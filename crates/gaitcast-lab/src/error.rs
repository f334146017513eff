//! The lab workflows' error type.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum LabError {
    #[error(transparent)]
    Bridge(#[from] gaitcast_bridge::BridgeError),
    #[error(transparent)]
    Bundle(#[from] gaitcast_bridge::BundleError),
    #[error(transparent)]
    Registry(#[from] gaitcast_registry::RegistryError),
    #[error(transparent)]
    Layout(#[from] gaitcast_layout::LayoutError),
    #[error(transparent)]
    Device(#[from] gaitcast_layout::InvalidDeviceName),
    /// A file that could not be read or written.
    #[error("{}: {what}: {source}", path.display())]
    Io {
        path: PathBuf,
        what: &'static str,
        source: std::io::Error,
    },
    /// A step refused with what to do instead.
    #[error("{0}")]
    Refused(String),
}

/// The lab workflows' result.
pub type Result<T> = std::result::Result<T, LabError>;
