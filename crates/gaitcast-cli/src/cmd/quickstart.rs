//! `gaitcast quickstart`: the main job on embedded defaults.
//!
//! It prepares the data every experiment reads (the synthetic paper-protocol set, and the real
//! HuGaDB import when the raw files are found beside the checkout), runs the quick paper
//! experiments on the synthetic set into the registry, and prints the headline table. Run again,
//! it recomputes nothing that is already in the registry.

use super::data::{
    DefectArg, HugadbArgs, OtherArg, ProcessingArg, SynthArgs, import_hugadb, synthesize,
};
use anyhow::Result;
use clap::Args;
use gaitcast_data::{Dataset, describe};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Args)]
pub struct QuickstartArgs {
    /// Where the raw HuGaDB v1 files are; skipped when absent.
    #[arg(long, default_value = "../shared/datasets/hugadb-v1")]
    pub hugadb: PathBuf,
    /// Folder for the datasets.
    #[arg(long, default_value = "data")]
    pub data: PathBuf,
    /// The experiments to run after the data is ready.
    #[arg(long, default_values = ["experiments/quick-current-time.yaml", "experiments/quick-target-window.yaml", "experiments/quick-self-labelling.yaml"])]
    pub experiments: Vec<PathBuf>,
    /// Prepare the data only.
    #[arg(long)]
    pub data_only: bool,
}

pub fn run(a: QuickstartArgs) -> Result<ExitCode> {
    let synthetic = a.data.join("synthetic");
    synthesize(&SynthArgs {
        out: synthetic.clone(),
        users: 5,
        seed: 0,
    })?;
    print!(
        "\n{}",
        describe::describe(&Dataset::open(&synthetic)?.manifest)
    );
    let mut code = ExitCode::SUCCESS;
    if a.hugadb.is_dir() {
        let out = a.data.join("hugadb-v1");
        code = import_hugadb(&HugadbArgs {
            src: a.hugadb.clone(),
            out: out.clone(),
            gyro_defect: DefectArg::Rescale,
            other_activity: OtherArg::KeepUnscored,
            processing: ProcessingArg::ZeroPhase,
        })?;
        print!("\n{}", describe::describe(&Dataset::open(&out)?.manifest));
    } else {
        println!(
            "\n{} not found: skipping the HuGaDB import",
            a.hugadb.display()
        );
    }
    println!("\ndatasets ready under {}/", a.data.display());
    if a.data_only {
        return Ok(code);
    }
    for spec in &a.experiments {
        println!("\n== {}", spec.display());
        let s = super::experiment::run(&super::experiment::RunArgs {
            spec: spec.clone(),
            // Two cores are the least a lab machine has; one-thread runs two at a time are
            // faster than one two-thread run for these small models.
            jobs: 2,
            ..Default::default()
        })?;
        if s.failed > 0 {
            code = ExitCode::FAILURE;
        }
    }
    // The suit pipeline offline: each fold's TCN replayed on its held-out user, as on a suit
    // (step accuracy, mode-switch latency; the report's "Suit pipeline" section).
    let current = a
        .experiments
        .iter()
        .any(|p| p.file_stem().is_some_and(|s| s == "quick-current-time"));
    if current {
        println!("\n== suit pipeline: quick-current-time's TCNs replayed on their held-out users");
        if let Err(e) = super::suit::eval(&super::suit::EvalArgs {
            model: "quick-current-time:tcn".into(),
            data: synthetic.clone(),
            pipeline: None,
        }) {
            eprintln!("suit evaluation failed: {e:#}");
            code = ExitCode::FAILURE;
        }
    }
    let sql = "SELECT experiment, model, count(DISTINCT \"user\") AS users, round(avg(value), 3) AS mean_auroc_at_0 \
               FROM experiment_metrics WHERE metric = 'auroc' AND class = 'macro' AND \"offset\" = 0 \
               GROUP BY experiment, model ORDER BY experiment, model";
    println!("\n{sql}");
    super::registry::query(sql, super::registry::Format::Table)?;
    println!("\nregistry: registry/gaitcast.duckdb (try: gaitcast query \"SELECT * FROM runs\")");
    let pages = super::report::run(&super::report::ReportArgs {
        experiment: None,
        out: None,
        all: true,
    })?;
    if let Some(index) = pages.last() {
        println!("\nthe report is at {}", index.display());
    }
    Ok(code)
}
