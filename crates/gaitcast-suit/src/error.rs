//! The one error type of the suit crate.
//!
//! Every variant says what was asked and what was found, so the bridge and the CLI can report it
//! as it is. Errors of the models crate are wrapped unchanged.

/// Errors raised while configuring or running the suit pipeline, or evaluating it offline.
#[derive(Debug, thiserror::Error)]
pub enum SuitError {
    /// A configuration value is out of range or inconsistent.
    #[error("invalid suit configuration: {0}")]
    Config(String),
    /// An input (a sample, a sequence, a model) does not fit what the pipeline expects.
    #[error("suit input: {0}")]
    Input(String),
    /// The model could not be streamed.
    #[error(transparent)]
    Model(#[from] gaitcast_models::ModelError),
}

/// The crate's result type.
pub type Result<T, E = SuitError> = std::result::Result<T, E>;
