//! The runner's error type: what failed, and where.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum RunnerError {
    #[error(transparent)]
    Spec(#[from] gaitcast_spec::SpecError),
    #[error(transparent)]
    Data(#[from] gaitcast_data::DataError),
    #[error(transparent)]
    Model(#[from] gaitcast_models::ModelError),
    #[error("random forest: {0}")]
    Forest(#[from] gaitcast_models::forest::ForestError),
    #[error(transparent)]
    Eval(#[from] gaitcast_eval::EvalError),
    #[error(transparent)]
    Registry(#[from] gaitcast_registry::RegistryError),
    #[error("suit pipeline: {0}")]
    Suit(#[from] gaitcast_suit::SuitError),
    #[error("{path}: {message}")]
    Write { path: PathBuf, message: String },
    #[error("{0}")]
    Plan(String),
}

impl RunnerError {
    pub(crate) fn io(path: impl Into<PathBuf>, e: std::io::Error) -> Self {
        RunnerError::Write {
            path: path.into(),
            message: e.to_string(),
        }
    }
}
