//! The read side's error type: what could not be read, and where.

#[derive(Debug, thiserror::Error)]
pub enum AnalysisError {
    #[error(transparent)]
    Spec(#[from] gaitcast_spec::SpecError),
    #[error(transparent)]
    Data(#[from] gaitcast_data::DataError),
    #[error(transparent)]
    Model(#[from] gaitcast_models::ModelError),
    #[error(transparent)]
    Eval(#[from] gaitcast_eval::EvalError),
    #[error(transparent)]
    Registry(#[from] gaitcast_registry::RegistryError),
    /// A reference (experiment, model, run) that names nothing, or more than one thing.
    #[error("{0}")]
    Reference(String),
}
