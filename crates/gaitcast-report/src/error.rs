//! The one error type of the report crate.

use std::path::PathBuf;

/// Why a page could not be rendered or written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The input data is inconsistent (e.g. a timeline whose signals are shorter than its time
    /// axis, or the same user scored twice for one model).
    #[error("invalid report input: {what}: {message}")]
    InvalidInput { what: String, message: String },

    /// A template failed to render (a bug in this crate's templates).
    #[error("template {name}: {source}")]
    Template {
        name: &'static str,
        #[source]
        source: minijinja::Error,
    },

    /// The view model could not be converted for the templates.
    #[error("view model: {0}")]
    ViewModel(#[from] serde_json::Error),

    /// Writing the page failed.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

impl ReportError {
    pub(crate) fn invalid(what: impl Into<String>, message: impl Into<String>) -> Self {
        Self::InvalidInput {
            what: what.into(),
            message: message.into(),
        }
    }
}

/// The crate's result type.
pub type Result<T> = std::result::Result<T, ReportError>;
