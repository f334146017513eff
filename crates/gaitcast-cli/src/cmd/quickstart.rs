//! `gaitcast quickstart`: the main job on embedded defaults.
//!
//! It prepares the data every experiment reads (the synthetic paper-protocol set, and the real
//! HuGaDB import when the raw files are found beside the checkout). With HuGaDB it then runs the
//! real-data quick experiment (`experiments/quick-hugadb.yaml`: four leave-one-user-out folds of
//! the headline experiment, TCN vs Random Forest), replays its TCNs through the suit pipeline,
//! renders the reports and prints the headline: whether the paper's effects show, with the
//! numbers (computed by `gaitcast_analysis::headline`). Without HuGaDB it runs the synthetic quick
//! experiments instead (with `--synthetic`, as well). Run again, it recomputes nothing that is
//! already in the registry.

use super::data::{
    DefectArg, HugadbArgs, OtherArg, ProcessingArg, SynthArgs, import_hugadb, synthesize,
};
use anyhow::{Context, Result};
use clap::Args;
use gaitcast_data::{Dataset, describe};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

#[derive(Args)]
pub struct QuickstartArgs {
    /// Where the raw HuGaDB v1 files are; the real-data experiment is skipped when absent.
    #[arg(long, default_value = "../shared/datasets/hugadb-v1")]
    pub hugadb: PathBuf,
    /// Folder for the datasets.
    #[arg(long, default_value = "data")]
    pub data: PathBuf,
    /// The real-data experiment, run when HuGaDB is found.
    #[arg(long, default_value = "experiments/quick-hugadb.yaml")]
    pub real: PathBuf,
    /// The synthetic experiments, run when HuGaDB is absent (or with --synthetic).
    #[arg(long, default_values = ["experiments/quick-current-time.yaml", "experiments/quick-target-window.yaml", "experiments/quick-self-labelling.yaml"])]
    pub experiments: Vec<PathBuf>,
    /// Run the synthetic experiments too when HuGaDB is found (about 6 more minutes on 2 cores).
    #[arg(long)]
    pub synthetic: bool,
    /// Prepare the data only.
    #[arg(long)]
    pub data_only: bool,
}

/// Where the time went, for the closing line.
#[derive(Default)]
struct Clock {
    parts: Vec<(&'static str, Duration)>,
}

impl Clock {
    fn time<T>(&mut self, what: &'static str, f: impl FnOnce() -> T) -> T {
        let started = Instant::now();
        let out = f();
        self.parts.push((what, started.elapsed()));
        out
    }
}

fn minutes(d: Duration) -> String {
    let s = d.as_secs_f64();
    if s >= 60.0 {
        format!("{} min {:02} s", (s / 60.0) as u64, (s % 60.0) as u64)
    } else {
        format!("{s:.1} s")
    }
}

/// Runs one experiment with two jobs; false when a run failed.
fn run_experiment(spec: &Path) -> Result<bool> {
    println!("\n== {}", spec.display());
    let s = super::experiment::run(&super::experiment::RunArgs {
        spec: spec.to_path_buf(),
        // Two cores are the least a lab machine has; one-thread runs two at a time are
        // faster than one two-thread run for these small models.
        jobs: 2,
        ..Default::default()
    })?;
    Ok(s.failed == 0)
}

/// Replays every fold's `model` of `experiment` on its held-out user through the suit pipeline
/// (step accuracy, mode-switch latency; the report's "Suit pipeline" section); false when it
/// failed (said on stderr: the rest of the quickstart still runs).
fn suit_replay(experiment: &str, model: &str, data: &Path) -> bool {
    println!("\n== suit pipeline: {experiment}'s {model} models replayed on their held-out users");
    match super::suit::eval(&super::suit::EvalArgs {
        model: format!("{experiment}:{model}"),
        data: data.to_path_buf(),
        pipeline: None,
    }) {
        Ok(()) => true,
        Err(e) => {
            eprintln!("suit evaluation failed: {e:#}");
            false
        }
    }
}

fn stem(p: &Path) -> String {
    p.file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default()
}

pub fn run(a: QuickstartArgs) -> Result<ExitCode> {
    let started = Instant::now();
    let mut clock = Clock::default();
    let mut code = ExitCode::SUCCESS;
    let synthetic = a.data.join("synthetic");
    clock.time("data", || -> Result<()> {
        synthesize(&SynthArgs {
            out: synthetic.clone(),
            users: 5,
            seed: 0,
        })?;
        print!(
            "\n{}",
            describe::describe(&Dataset::open(&synthetic)?.manifest)
        );
        Ok(())
    })?;
    let real_data = a.data.join("hugadb-v1");
    let have_hugadb = a.hugadb.is_dir();
    if have_hugadb {
        clock.time("HuGaDB import", || -> Result<()> {
            code = import_hugadb(&HugadbArgs {
                src: a.hugadb.clone(),
                out: real_data.clone(),
                gyro_defect: DefectArg::Rescale,
                other_activity: OtherArg::KeepUnscored,
                processing: ProcessingArg::Causal,
                rate_in_hz: gaitcast_data::hugadb::SOURCE_RATE_HZ,
            })?;
            print!(
                "\n{}",
                describe::describe(&Dataset::open(&real_data)?.manifest)
            );
            Ok(())
        })?;
    } else {
        println!(
            "\n{} not found: skipping the HuGaDB import; the synthetic quick experiments run instead \
             (their numbers are no result: the data is generated)",
            a.hugadb.display()
        );
    }
    println!("\ndatasets ready under {}/", a.data.display());
    if a.data_only {
        return Ok(code);
    }

    let real = have_hugadb.then(|| stem(&a.real));
    if real.is_some() {
        let ok = clock.time("real-data runs", || run_experiment(&a.real))?;
        if !ok {
            code = ExitCode::FAILURE;
        }
        let name = stem(&a.real);
        if !clock.time("suit replay", || suit_replay(&name, "tcn", &real_data)) {
            code = ExitCode::FAILURE;
        }
    }
    let synthetic_run = !have_hugadb || a.synthetic;
    if synthetic_run {
        let ok = clock.time("synthetic runs", || -> Result<bool> {
            let mut ok = true;
            for spec in &a.experiments {
                ok &= run_experiment(spec)?;
            }
            Ok(ok)
        })?;
        if !ok {
            code = ExitCode::FAILURE;
        }
        if a.experiments
            .iter()
            .any(|p| stem(p) == "quick-current-time")
            && !clock.time("suit replay (synthetic)", || {
                suit_replay("quick-current-time", "tcn", &synthetic)
            })
        {
            code = ExitCode::FAILURE;
        }
    }

    let sql = gaitcast_analysis::headline::MODELS_AT_K_SQL;
    println!("\n{sql}");
    super::registry::query(sql, super::registry::Format::Table)?;
    println!("\nregistry: registry/gaitcast.duckdb (try: gaitcast query \"SELECT * FROM runs\")");
    let pages = clock.time("reports", || {
        super::report::run(&super::report::ReportArgs {
            experiment: None,
            out: None,
            all: true,
        })
    })?;

    // The headline of the real-data experiment, or of the synthetic current-time one.
    let headline_of = real.clone().or_else(|| {
        a.experiments
            .iter()
            .map(|p| stem(p))
            .find(|s| s == "quick-current-time")
    });
    if let Some(name) = headline_of {
        let ws =
            gaitcast_runner::Workspace::at(std::env::current_dir().context("the current folder")?);
        let reg = gaitcast_analysis::report::open(&ws.registry)?;
        let h = gaitcast_analysis::headline::gather(&ws.root, &reg, &name)?;
        println!("\n==================== headline ====================");
        print!("{h}");
        if real.is_some() {
            println!(
                "\n{} The reported result is the full experiment \
                 (experiments/hugadb-current-time.yaml: 15 users, 3 seeds, about 90 min here), \
                 whose runs include these.",
                h.summary()
            );
        } else {
            println!(
                "\nThese numbers come from generated data (HuGaDB was not found at {}): they test \
                 the pipeline, not the paper.",
                a.hugadb.display()
            );
        }
    }
    let parts = clock
        .parts
        .iter()
        .map(|(what, d)| format!("{what} {}", minutes(*d)))
        .collect::<Vec<_>>()
        .join(", ");
    println!("\nwall time: {} ({parts})", minutes(started.elapsed()));
    if let Some(index) = pages.last() {
        println!("the report is at {}", index.display());
    }
    Ok(code)
}
