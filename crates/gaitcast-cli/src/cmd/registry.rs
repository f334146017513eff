//! `gaitcast query` and `gaitcast registry …`: SQL over the results, and catalog upkeep.

use anyhow::{Context, Result};
use clap::{Subcommand, ValueEnum};
use gaitcast_registry::{Registry, RegistryError, RegistryWarning};
use std::path::PathBuf;

#[derive(Clone, Copy, ValueEnum)]
pub enum Format {
    Table,
    Csv,
    Json,
}

#[derive(Subcommand)]
pub enum RegistryCommand {
    /// Recreate the DuckDB catalog from the run folders alone.
    Rebuild,
    /// Index run folders the catalog does not know yet (after a crash or a busy catalog).
    /// Skips the walk over the folders when `runs/` has not changed since the last index.
    Index {
        /// Walk every run folder and re-read those whose files changed in place (a file
        /// edited or torn on disk; gaitcast itself only ever adds or replaces whole folders).
        #[arg(long)]
        full: bool,
    },
}

/// The registry of the checkout in the current folder ([`gaitcast_layout::Checkout`]).
pub(crate) fn root() -> Result<PathBuf> {
    let here = std::env::current_dir().context("the current folder")?;
    Ok(gaitcast_layout::Checkout::new(here).registry())
}

/// Says on stderr, a line each, what the registry worked around.
pub(crate) fn say_warnings(warnings: impl IntoIterator<Item = RegistryWarning>) {
    for warning in warnings {
        eprintln!("{warning}");
    }
}

/// The registry for reading ([`Registry::open_for_reading`]: read-only, or a snapshot of the
/// files while another process writes the catalog), its warnings said.
pub(crate) fn open_read() -> Result<Registry> {
    let root = root()?;
    match Registry::open_for_reading(&root) {
        Err(RegistryError::NoCatalog { .. }) => {
            anyhow::bail!(
                "{}: no registry yet; run an experiment first",
                root.display()
            )
        }
        opened => {
            let mut reg = opened?;
            say_warnings(reg.take_warnings());
            Ok(reg)
        }
    }
}

/// Runs one read-only SQL statement. A busy catalog (another process writing) is answered from
/// a snapshot of the files.
/// Says on stderr when complete run folders are missing from the catalog
/// ([`Registry::unindexed_run_folders`]): queries joining `runs` would silently miss them.
fn warn_unindexed(reg: &Registry) {
    let missing = reg.unindexed_run_folders();
    if missing > 0 {
        eprintln!(
            "warning: {missing} run folder(s) under {} are not in the catalog yet; run `gaitcast registry index`",
            gaitcast_layout::RegistryLayout::new(reg.root())
                .runs()
                .display()
        );
    }
}

pub fn query(sql: &str, format: Format) -> Result<()> {
    let reg = open_read()?;
    warn_unindexed(&reg);
    let result = reg.query(sql)?;
    match format {
        Format::Table => print!("{}", result.to_table()),
        Format::Csv => print!("{}", result.to_csv()),
        Format::Json => println!("{}", result.to_json()),
    }
    // A read-only catalog has nothing to write back: the process ends without tearing down
    // DuckDB's instance (its function catalog and caches), a tenth of a short query's time.
    std::mem::forget(reg);
    Ok(())
}

pub fn run(c: &RegistryCommand) -> Result<()> {
    let root = root()?;
    match c {
        RegistryCommand::Rebuild => {
            let (mut reg, report) = Registry::rebuild(&root)?;
            say_warnings(reg.take_warnings());
            println!(
                "rebuilt {}: {} runs, {} experiments, {} deployments; {} folders skipped",
                root.display(),
                report.indexed.len(),
                report.experiments,
                report.deployments,
                report.skipped.len()
            );
        }
        RegistryCommand::Index { full } => {
            let mut reg = Registry::open(&root)?;
            say_warnings(reg.take_warnings());
            let report = if *full {
                reg.index_changed()?
            } else {
                reg.index_new()?
            };
            println!(
                "indexed {} new runs into {}; {} folders skipped",
                report.indexed.len(),
                root.display(),
                report.skipped.len()
            );
        }
    }
    Ok(())
}
