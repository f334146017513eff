//! The runner: protocols, execution, the on-disk queue and resume.
//!
//! - [`runner`]: plan an experiment against the registry ([`plan`]), execute its pending runs
//!   ([`execute_pending`]) with atomic run folders, claims and indexing;
//! - [`execute`]: one run — cross-validation (fit on the fold's training users, estimate and
//!   score the test users) or the self-labelling days (paper Algorithm 1, one arm's chain of
//!   days);
//! - [`day0`]: the trainings of the self-labelling days, each distinct one computed once and
//!   shared (content-addressed under `registry/shared/day0/` and `registry/shared/days/`);
//! - [`estimate`]: the expected run time of an experiment's pending runs, from what the
//!   registry measured (`gaitcast check`);
//! - [`evaluate`]: AUROC per target-window offset, the repeat baseline, accuracy, confusion;
//! - [`results`]: the Parquet files of a run (the registry's contract);
//! - [`progress`]: the typed events an execution reports ([`Progress`], the one-line
//!   [`RunSummary`] of a finished run); the runner never prints;
//! - [`queue`]: `queue add` and `worker`.
//!
//! Reading finished results back (reports, comparisons, the headline) is `gaitcast-analysis`'s
//! work; the runner only plans, executes and records.

pub mod claims;
pub mod day0;
pub mod error;
pub mod estimate;
pub mod evaluate;
pub mod execute;
pub mod executor;
pub mod live;
pub mod progress;
pub mod queue;
pub mod results;
pub mod runner;
mod select;
pub mod slurm;
pub mod suit_eval;
pub mod system;

pub use error::RunnerError;
pub use progress::{EpochProgress, Progress, RunEvent, RunSummary, SkipReason};
pub use runner::{
    Outcome, Planned, Summary, Workspace, checkpointed, code_version, execute_pending, facts, plan,
};
