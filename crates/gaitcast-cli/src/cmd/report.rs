//! `gaitcast report`: the HTML report of an experiment, from the registry alone.

use anyhow::{Context, Result};
use clap::Args;
use gaitcast_runner::Workspace;
use gaitcast_runner::report::{experiments, gather, index_entry, open};
use std::path::PathBuf;

#[derive(Args)]
pub struct ReportArgs {
    /// The experiment (its name in the registry).
    #[arg(required_unless_present = "all")]
    pub experiment: Option<String>,
    /// Output folder; default reports/<experiment>.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Refresh every experiment's report and the index page under reports/.
    #[arg(long)]
    pub all: bool,
}

/// Renders the requested reports; returns the pages written.
pub fn run(a: &ReportArgs) -> Result<Vec<PathBuf>> {
    let ws = Workspace::at(std::env::current_dir().context("the current folder")?);
    let reg = open(&ws)?;
    let names = if a.all {
        experiments(&reg)?
    } else {
        a.experiment.clone().into_iter().collect()
    };
    let base = ws.root.join("reports");
    let mut pages = Vec::new();
    let mut entries = Vec::new();
    for name in &names {
        let data = gather(&ws, &reg, name)?;
        let html = gaitcast_report::render_experiment(&data)?;
        let dir = match (&a.out, a.all) {
            (Some(o), false) => o.clone(),
            _ => base.join(name),
        };
        let page = gaitcast_report::write_report(&dir, &html)?;
        println!("report: {}", page.display());
        entries.push(index_entry(&data));
        pages.push(page);
    }
    if a.all {
        let html = gaitcast_report::render_index(&entries)?;
        let page = gaitcast_report::write_report(&base, &html)?;
        println!("index: {}", page.display());
        pages.push(page);
    }
    Ok(pages)
}
