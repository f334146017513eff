//! The read side: registry rows turned into results. The runner plans, executes and records;
//! everything that reads finished results back — the report's data, comparisons, sweeps, run
//! diffs, the days' declared tests and the headline — lives here, used by the CLI, the
//! quickstart and the tests alike.
//!
//! - [`report`]: everything an experiment's page shows ([`report::gather`]), the index entries;
//! - [`compare`]: experiments, models, sweep variants or runs side by side, the sweep page's
//!   data, two runs key by key ([`compare::diff_runs`]);
//! - [`days_tests`]: the self-labelling days' declared tests over users;
//! - [`headline`]: an experiment's headline numbers and whether they show the paper's effects
//!   (what `gaitcast quickstart` prints), from the report's own data;
//! - [`users`]: the one user-level statistic (each user's runs averaged first, then over users).
//!
//! Every function takes the checkout root (dataset paths in specs are relative to it) and an
//! open [`gaitcast_registry::Registry`]; none writes.

pub mod compare;
pub mod days_tests;
pub mod error;
pub mod fleet;
pub mod headline;
pub mod report;

pub use error::AnalysisError;

/// The read side's result.
pub type Result<T> = std::result::Result<T, AnalysisError>;
