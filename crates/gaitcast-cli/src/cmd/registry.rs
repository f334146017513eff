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
    Index,
}

/// The registry of the checkout in the current folder (the runner's [`Workspace`] says where).
///
/// [`Workspace`]: gaitcast_runner::Workspace
pub(crate) fn root() -> Result<PathBuf> {
    let here = std::env::current_dir().context("the current folder")?;
    Ok(gaitcast_runner::Workspace::at(here).registry)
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
/// Says on stderr when complete run folders are missing from the catalog (a run finished while
/// the catalog was busy): queries joining `runs` would silently miss them.
///
/// Constant in the number of runs where the file system counts a folder's subfolders in its
/// link count (ext4, XFS, tmpfs: `nlink` = 2 + subfolders): when `runs/` has no more subfolders
/// than the catalog has runs, no complete folder can be missing, and nothing is listed.
/// Otherwise (dot-folders of runs under way or moved aside, or a file system that reports 1)
/// the folders are listed and counted.
fn warn_unindexed(reg: &Registry) {
    let layout = gaitcast_layout::RegistryLayout::new(reg.root());
    let Ok(meta) = std::fs::metadata(layout.runs()) else {
        return;
    };
    let indexed = reg.query("SELECT count(*) FROM runs").ok().and_then(|r| {
        r.rows
            .first()
            .and_then(|row| row.first())
            .and_then(|v| v.as_i64())
    });
    if let (Some(subfolders), Some(indexed)) = (counted_subfolders(&meta), indexed)
        && subfolders <= indexed
    {
        return;
    }
    let Ok(entries) = std::fs::read_dir(layout.runs()) else {
        return;
    };
    let folders = entries
        .flatten()
        .filter(|e| !e.file_name().to_string_lossy().starts_with('.'))
        .count() as i64;
    let indexed = indexed.unwrap_or(folders);
    if folders > indexed {
        eprintln!(
            "warning: {} run folder(s) under {} are not in the catalog yet; run `gaitcast registry index`",
            folders - indexed,
            layout.runs().display()
        );
    }
}

/// The number of subfolders a folder's link count says it has, where the file system keeps
/// that count (a link count of 2 or more); `None` where it does not (1, or not Unix).
fn counted_subfolders(meta: &std::fs::Metadata) -> Option<i64> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        let links = i64::try_from(meta.nlink()).ok()?;
        (links >= 2).then_some(links - 2)
    }
    #[cfg(not(unix))]
    {
        let _ = meta;
        None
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
        RegistryCommand::Index => {
            let mut reg = Registry::open(&root)?;
            say_warnings(reg.take_warnings());
            let report = reg.index_new()?;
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
