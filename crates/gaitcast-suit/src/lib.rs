//! The suit runtime of gaitcast: the paper's closed-loop controller (Sec. III, "Closed-loop
//! controller"), without networking and without the motor's PID.
//!
//! Per sample, at the data rate:
//!
//! ```text
//! features ──TcnStreamer──▶ target window [2N+1][3] ─┐
//! thigh angle/velocity ──phase (per leg)──▶ T1, T2, T3 ─┴─step──▶ step class ──reference──▶ motor reference (per leg)
//! ```
//!
//! - [`phase`]: the per-leg online gait-phase estimator (T1 start of stance, T2 toe-off, T3
//!   predicted end of swing, stance/swing and a normalised phase);
//! - [`step`]: current-step estimation, the window emitted at T2 averaged over `T1 ..= T3`;
//! - [`reference`]: the motor reference, a small release in stance and a half-sine bump in
//!   swing with a gain per walking mode;
//! - [`pipeline`]: [`Pipeline`] (streaming TCN + controller, hot model swap that keeps the
//!   history), [`Controller`] (the same fed with windows computed elsewhere),
//!   [`samples_from_sequence`];
//! - [`eval`]: the same pipeline offline on recorded sequences: step accuracy (steady and
//!   transition steps, per transition), mode-switch latency and the lead or lag in steps,
//!   per-user aggregates, as plain records;
//! - the error type, [`SuitError`] (module [`error`]).
//!
//! ```no_run
//! use gaitcast_suit::{Pipeline, PipelineConfig, samples_from_sequence};
//! # fn run(model: &gaitcast_models::TrainedModel, seq: &gaitcast_data::Sequence)
//! #     -> Result<(), gaitcast_suit::SuitError> {
//! let mut pipeline = Pipeline::new(model, PipelineConfig::default())?;
//! for sample in samples_from_sequence(seq, pipeline.features())? {
//!     let out = pipeline.push(&sample)?;
//!     for step in &out.steps {
//!         println!("{} step {}..{}: {}", step.leg.name(), step.t1, step.t3, step.class);
//!     }
//!     let _motor = out.reference; // [left, right]
//! }
//! # Ok(()) }
//! ```

pub mod error;
pub mod eval;
pub mod phase;
pub mod pipeline;
pub mod reference;
pub mod step;

pub use error::SuitError;
pub use eval::{
    EvalSummary, SequenceEval, StepRecord, SwitchRecord, TRANSITIONS, TransitionCount, UserSummary,
    by_transition, evaluate_sequence, per_user, pool, score_sequence, summarize, transition_name,
};
pub use phase::{GaitEvent, GaitPhase, LegPhase, PhaseConfig, PhaseEstimator};
pub use pipeline::{
    Controller, Leg, LegSample, Output, Pipeline, PipelineConfig, Sample, StepEvent,
    samples_from_sequence,
};
pub use reference::{ClassGains, ReferenceConfig, ReferenceGenerator};
pub use step::{StepEstimate, estimate_step};
