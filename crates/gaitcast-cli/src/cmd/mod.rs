//! One module per subcommand.

pub mod bridge;
pub mod data;
pub mod diff;
pub mod experiment;
pub mod model;
pub mod quickstart;
pub mod registry;
pub mod report;
pub mod rollout;
pub mod serve;
pub mod slurm;
pub mod suit;
pub mod trust;
