//! `gaitcast run --executor slurm`, `gaitcast status`, `gaitcast cancel` and the array task
//! entry point `gaitcast slurm-task`: output and exit codes over `gaitcast_runner::slurm`.

use super::experiment::{describe_plan, workspace};
use crate::progress::Reporter;
use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use gaitcast_runner::runner::{Outcome, execute_one, plan};
use gaitcast_runner::slurm::{self, SlurmOptions};
use gaitcast_runner::{Planned, Workspace};
use std::path::{Path, PathBuf};

/// Where the runs of `gaitcast run` execute.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ValueEnum)]
pub enum Executor {
    /// In this process, `--jobs` at a time.
    #[default]
    Local,
    /// As one Slurm job array (`sbatch --array`), one task per pending run.
    Slurm,
}

/// Scheduler options of `--executor slurm` (defaults per architecture: TCN and forest 1 CPU,
/// 2 GiB, 60 / 30 min; Transformer 2 CPUs, 4 GiB, 240 min).
#[derive(Args, Clone, Debug, Default)]
pub struct SlurmArgs {
    /// At most this many array tasks at once (`--array=…%N`).
    #[arg(long)]
    pub throttle: Option<usize>,
    /// Slurm partition.
    #[arg(long)]
    pub partition: Option<String>,
    /// Slurm account.
    #[arg(long)]
    pub account: Option<String>,
    /// CPUs per task (overrides the per-architecture default).
    #[arg(long)]
    pub cpus: Option<u32>,
    /// Memory per task in MiB.
    #[arg(long)]
    pub mem_mb: Option<u64>,
    /// Time limit per task in minutes.
    #[arg(long)]
    pub time_min: Option<u64>,
    /// A further sbatch option, as it is (repeatable): `--sbatch-arg=--qos=long`.
    #[arg(long = "sbatch-arg", allow_hyphen_values = true)]
    pub sbatch_args: Vec<String>,
}

impl SlurmArgs {
    pub fn options(&self) -> SlurmOptions {
        SlurmOptions {
            throttle: self.throttle,
            partition: self.partition.clone(),
            account: self.account.clone(),
            cpus: self.cpus,
            mem_mb: self.mem_mb,
            time_min: self.time_min,
            extra: self.sbatch_args.clone(),
            gaitcast: None,
        }
    }
}

/// Prints what a submission did.
pub fn print_submission(planned: &Planned, submission: Option<&slurm::Submission>) {
    match submission {
        None => println!(
            "nothing to submit: every run of {} is done or in a live task of an earlier submission",
            planned.spec.name()
        ),
        Some(s) => {
            println!(
                "submitted job {} ({} array tasks; {} runs done, {} in flight left out)",
                s.job_id,
                s.runs.len(),
                s.done,
                s.in_flight
            );
            println!("  manifest and logs: {}", s.dir.display());
            println!(
                "  follow it with: gaitcast status {}",
                planned.spec_path.display()
            );
        }
    }
}

#[derive(Args)]
pub struct StatusArgs {
    /// The experiment: its spec file, or its name in the registry.
    pub experiment: String,
}

/// The spec of `experiment`: a path as given, or the path the registry stored for the name.
fn spec_of(ws: &Workspace, experiment: &str) -> Result<PathBuf> {
    let path = Path::new(experiment);
    if path.is_file() {
        return Ok(path.to_path_buf());
    }
    let mut reg = gaitcast_registry::Registry::open_for_reading(&ws.registry)?;
    super::registry::say_warnings(reg.take_warnings());
    let found = reg.experiment(experiment)?.with_context(|| {
        format!("no spec file {experiment} and no experiment of that name in the registry")
    })?;
    let spec = found
        .spec_path
        .with_context(|| format!("experiment {experiment} has no stored spec path"))?;
    Ok(ws.root.join(spec))
}

pub fn status(a: &StatusArgs) -> Result<bool> {
    let ws = workspace()?;
    let planned = plan(&ws, &spec_of(&ws, &a.experiment)?)?;
    let lines = slurm::status(&ws, &planned)?;
    let mut counts = std::collections::BTreeMap::<&str, usize>::new();
    println!(
        "{:<16}  {:<8}  {:<6}  {:<8}  {:<11}  {:<12}  log",
        "run", "model", "user", "state", "scheduler", "task"
    );
    for l in &lines {
        *counts.entry(l.state).or_default() += 1;
        println!(
            "{:<16}  {:<8}  {:<6}  {:<8}  {:<11}  {:<12}  {}",
            l.run_id,
            l.model,
            l.user.as_deref().unwrap_or("-"),
            l.state,
            l.scheduler.as_deref().unwrap_or("-"),
            l.task.as_deref().unwrap_or("-"),
            l.log
                .as_ref()
                .map_or("-".to_string(), |p| p.display().to_string())
        );
    }
    let summary: Vec<String> = counts.iter().map(|(k, v)| format!("{v} {k}")).collect();
    println!(
        "{}: {} runs: {}",
        planned.spec.name(),
        lines.len(),
        summary.join(", ")
    );
    Ok(!counts.contains_key("failed"))
}

pub fn cancel(a: &StatusArgs) -> Result<()> {
    let ws = workspace()?;
    let name = match Path::new(&a.experiment).is_file() {
        true => plan(&ws, Path::new(&a.experiment))?.spec.name().to_string(),
        false => a.experiment.clone(),
    };
    let jobs = slurm::cancel(&ws, &name)?;
    if jobs.is_empty() {
        println!("{name}: no live Slurm task to cancel");
    } else {
        println!("{name}: cancelled job(s) {}", jobs.join(", "));
    }
    Ok(())
}

#[derive(Args)]
pub struct TaskArgs {
    /// The submission's manifest.json.
    pub manifest: PathBuf,
    /// The array task index (`$SLURM_ARRAY_TASK_ID`).
    pub index: usize,
}

/// One array task: exactly one run of the manifest. Exit status 0 when the run is done (now or
/// before), 1 when it failed (its `run.json` holds the error; the next submission retries it).
pub fn task(a: &TaskArgs) -> Result<bool> {
    let (manifest, run) = slurm::task_run(&a.manifest, a.index)?;
    let ws = Workspace::at(manifest.root.clone());
    if ws.code_version != manifest.code_version {
        bail!(
            "slurm task: this gaitcast is {}, the submission was made with {}: submit again",
            ws.code_version,
            manifest.code_version
        );
    }
    let planned = plan(&ws, &manifest.spec)?;
    slurm::check_task(&manifest, &planned, &run)?;
    describe_plan(&planned);
    // A task's output is its log: plain lines, the same summary line as `gaitcast run`.
    let progress = Reporter::plain();
    let outcome = execute_one(&ws, &planned, &run, &|e| progress.event(e))?;
    Ok(match outcome {
        Outcome::Done(_) | Outcome::AlreadyDone => true,
        Outcome::Skipped => {
            println!("run {run}: held by another worker; this task leaves it to that one");
            true
        }
        Outcome::Failed { .. } => false,
    })
}
