//! `gaitcast diff RUN RUN`: two runs key by key, from the registry alone
//! ([`gaitcast_analysis::compare::diff_runs`]).

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use gaitcast_analysis::compare::diff_runs;
use gaitcast_analysis::report::open;
use gaitcast_runner::Workspace;

#[derive(Clone, Copy, Default, ValueEnum)]
pub enum DiffFormat {
    /// Aligned text for a terminal.
    #[default]
    Text,
    /// One JSON object (the library's `RunDiff`).
    Json,
}

#[derive(Args)]
pub struct DiffArgs {
    /// The first run (A): its id or a prefix of exactly one.
    pub a: String,
    /// The second run (B); differences read B − A.
    pub b: String,
    #[arg(long, value_enum, default_value_t)]
    pub format: DiffFormat,
}

/// Prints the diff of the two runs.
pub fn run(a: &DiffArgs) -> Result<()> {
    let ws = Workspace::at(std::env::current_dir().context("the current folder")?);
    let reg = open(&ws.registry)?;
    let diff = diff_runs(&reg, &a.a, &a.b)?;
    match a.format {
        DiffFormat::Text => print!("{}", diff.to_text()),
        DiffFormat::Json => println!("{}", diff.to_json()),
    }
    Ok(())
}
