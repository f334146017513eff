//! `gaitcast check`, `run`, `queue`, `worker`: experiments from YAML to registry. Their
//! progress (bars on a terminal, plain lines in a log) is [`crate::progress::Reporter`]'s.

use crate::progress::Reporter;
use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use gaitcast_runner::executor::{Execution, Executor, Local, Slurm};
use gaitcast_runner::runner::Planned;
use gaitcast_runner::{Summary, Workspace, plan, queue};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Args)]
pub struct CheckArgs {
    /// Experiment specs to validate and plan.
    #[arg(required = true)]
    pub specs: Vec<PathBuf>,
}

#[derive(Args, Default)]
pub struct RunArgs {
    /// The experiment spec.
    pub spec: PathBuf,
    /// Runs executed at once (local executor).
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Execute only these models' runs (the spec's model names, comma-separated). The
    /// experiment still records every run it plans: the other models run later, and δ and
    /// the report see what is missing.
    #[arg(long, value_delimiter = ',', value_name = "MODEL,...")]
    pub models: Vec<String>,
    /// Where the runs execute: here, or as a Slurm job array.
    #[arg(long, value_enum, default_value_t)]
    pub executor: super::slurm::Executor,
    #[command(flatten)]
    pub slurm: super::slurm::SlurmArgs,
}

#[derive(Subcommand)]
pub enum ExperimentCommand {
    /// Declare the spec's claims (its `compare:` and `days-tests:`) now, before results: one
    /// line appended to `<spec>.declared.jsonl` beside the spec (commit it) and to the
    /// registry's copy. A claim is declared only if this predates the first result of every
    /// run it reads; a recipe edited later needs a new declaration, before new results.
    Declare {
        spec: PathBuf,
        /// What was known when declaring (earlier results on these users, …), kept with it.
        #[arg(long)]
        note: Option<String>,
    },
    /// How each claim of an experiment stands: declared or exploratory, with both dates.
    Claims { experiment: String },
}

#[derive(Subcommand)]
pub enum QueueCommand {
    /// Validate specs and queue them.
    Add {
        #[arg(required = true)]
        specs: Vec<PathBuf>,
    },
    /// List the queued experiments.
    List,
}

#[derive(Args)]
pub struct WorkerArgs {
    /// Runs executed at once.
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
}

pub(crate) fn workspace() -> Result<Workspace> {
    Ok(Workspace::at(
        std::env::current_dir().context("the current folder")?,
    ))
}

/// Prints the plan of one experiment: runs per model, done and pending, and which models
/// `--models` leaves out.
pub fn describe_plan(p: &Planned) {
    let mut per_model: BTreeMap<&str, (usize, usize, bool)> = BTreeMap::new();
    for r in &p.runs {
        let e = per_model.entry(r.model.as_str()).or_default();
        e.0 += 1;
        e.2 = p.selects(r);
        if p.done.contains(r.id.as_str()) {
            e.1 += 1;
        }
    }
    let done: usize = per_model.values().map(|e| e.1).sum();
    let pending = p.pending().len();
    let left_out = p.runs.len() - done - pending;
    println!(
        "{}: {} runs ({} done, {} to run{}) on {} [{}]",
        p.spec_path.display(),
        p.runs.len(),
        done,
        pending,
        if left_out > 0 {
            format!(", {left_out} left for later: their models are not in --models")
        } else {
            String::new()
        },
        p.spec.dataset().path,
        p.dataset.manifest.fingerprint
    );
    for (model, (n, done, selected)) in per_model {
        let note = if selected { "" } else { ", not in --models" };
        println!("  {model:<14} {n:>4} runs, {done:>4} done{note}");
    }
    // The self-labelling days share every distinct training (gaitcast_runner::day0).
    if p.runs.iter().any(|r| {
        matches!(
            r.protocol,
            gaitcast_spec::RunProtocol::SelfLabellingDays { .. }
        )
    }) {
        if let gaitcast_spec::Protocol::SelfLabellingDays(d) = p.spec.protocol() {
            let from = match (&p.test_dataset, d.new_users_from_test) {
                (Some(t), true) => t,
                _ => &p.dataset,
            };
            let facts = gaitcast_runner::facts(from);
            let new = p.spec.new_users(&facts);
            let not: Vec<&String> = facts.users.iter().filter(|u| !new.contains(u)).collect();
            let names: Vec<&str> = not.iter().map(|u| u.as_str()).collect();
            println!(
                "  new users: {} of {} in {}{}",
                new.len(),
                facts.users.len(),
                from.manifest.name,
                if !not.is_empty() {
                    format!(
                        " (not: {}: fewer than {} {} groups, or not listed)",
                        names.join(", "),
                        d.days,
                        d.groups.name()
                    )
                } else {
                    String::new()
                }
            );
        }
        let t = gaitcast_runner::day0::trainings(&p.runs, &p.dataset.manifest.name);
        println!(
            "  trainings: {} planned, {} with day 0 shared, {} distinct (each trained once, shared through registry/shared/)",
            t.planned, t.day0_shared, t.distinct
        );
    }
}

fn duration(s: f64) -> String {
    if s >= 3600.0 {
        format!("{:.1} h", s / 3600.0)
    } else if s >= 60.0 {
        format!("{:.1} min", s / 60.0)
    } else {
        format!("{s:.1} s")
    }
}

/// Prints the expected run time of the pending runs from what the registry measured
/// ([`gaitcast_runner::estimate`]); nothing when no run is pending.
pub fn describe_estimate(ws: &Workspace, p: &Planned) -> Result<()> {
    if p.pending().is_empty() {
        return Ok(());
    }
    let e = gaitcast_runner::estimate::estimate(ws, p)?;
    let resumable = gaitcast_runner::checkpointed(ws, p);
    if !resumable.is_empty() {
        println!(
            "  {} of the runs to run continue from their trainings' checkpoints ({}): the estimate counts them whole",
            resumable.len(),
            ws.layout().checkpoints().display()
        );
    }
    println!(
        "estimate from this registry's finished runs on {} (median per training, same dataset):",
        p.spec.dataset().path
    );
    let mut missing = Vec::new();
    for m in &e.models {
        if m.pending_runs == 0 {
            continue;
        }
        match (&m.measured, m.seconds()) {
            (Some(x), Some(secs)) => println!(
                "  {:<14} {} trainings × {:.1} s (median of {} trainings in {} runs, {}) + {} runs × {:.1} s = {}{}",
                m.model,
                m.trainings,
                x.training_s,
                x.trainings,
                x.runs,
                match x.per_epoch {
                    _ if x.same_recipe => "same recipe".to_owned(),
                    Some((epoch_s, epochs)) => format!(
                        "same architecture, another recipe: {epoch_s:.1} s an epoch × the {epochs} epochs this one allows"
                    ),
                    None => "same architecture, another recipe".to_owned(),
                },
                m.pending_runs,
                x.overhead_s,
                duration(secs),
                if x.per_epoch.is_some() {
                    " at most (early stopping may end sooner)"
                } else {
                    ""
                }
            ),
            _ => {
                missing.push(m.model.as_str());
                let design = if m.design.is_empty() {
                    String::new()
                } else {
                    format!(" ({} design)", m.design)
                };
                println!(
                    "  {:<14} {} trainings: no finished {}{design} run on this dataset in this registry, not estimated",
                    m.model, m.trainings, m.arch
                );
            }
        }
    }
    let (total, _) = e.total_s();
    if total <= 0.0 {
        // Nothing measured to go by (a fresh registry): no figure rather than a zero.
        println!(
            "  total: not estimated, this registry has no finished run of these architectures"
        );
        return Ok(());
    }
    println!(
        "  total {} of run time as measured (at --jobs N on N free cores about 1/N of it){}",
        duration(total),
        if missing.is_empty() {
            String::new()
        } else {
            format!(", without {}", missing.join(", "))
        }
    );
    Ok(())
}

pub fn check(a: &CheckArgs) -> Result<()> {
    let ws = workspace()?;
    let mut failed = 0;
    for spec in &a.specs {
        match plan(&ws, spec) {
            Ok(p) => {
                describe_plan(&p);
                describe_estimate(&ws, &p)?;
            }
            Err(e) => {
                failed += 1;
                eprintln!("{e}");
            }
        }
    }
    anyhow::ensure!(
        failed == 0,
        "{failed} of {} specs are invalid",
        a.specs.len()
    );
    Ok(())
}

pub fn print_summary(s: &Summary, secs: f64) {
    let halving = if s.stopped + s.rung_trainings > 0 {
        format!(
            "; successive halving: {} rung trainings, {} runs stopped",
            s.rung_trainings, s.stopped
        )
    } else {
        String::new()
    };
    println!(
        "{} runs executed ({} done, {} failed, {} skipped), {} already done{halving}; {:.1} s",
        s.done + s.failed,
        s.done,
        s.failed,
        s.skipped,
        s.already_done,
        secs
    );
}

pub fn run(a: &RunArgs) -> Result<Summary> {
    let ws = workspace()?;
    let mut planned = plan(&ws, &a.spec)?;
    if !a.models.is_empty() {
        planned.select_models(&a.models)?;
    }
    describe_plan(&planned);
    let executor: Box<dyn Executor> = match a.executor {
        super::slurm::Executor::Local => Box::new(Local { jobs: a.jobs }),
        super::slurm::Executor::Slurm => Box::new(Slurm {
            options: a.slurm.options(),
        }),
    };
    // A submission executes nothing here: no bars to draw.
    let progress = match a.executor {
        super::slurm::Executor::Local => Reporter::new(),
        super::slurm::Executor::Slurm => Reporter::plain(),
    };
    let clock = Instant::now();
    let execution = executor.execute(&ws, &planned, &|e| progress.event(e));
    // The bars go before the closing lines (and before an error's message).
    progress.finish();
    match execution? {
        Execution::Finished(summary) => {
            print_summary(&summary, clock.elapsed().as_secs_f64());
            Ok(summary)
        }
        Execution::Submitted(submission) => {
            super::slurm::print_submission(&planned, submission.as_ref());
            Ok(Summary::default())
        }
    }
}

pub fn queue_cmd(c: &QueueCommand) -> Result<()> {
    let ws = workspace()?;
    match c {
        QueueCommand::Add { specs } => {
            for s in specs {
                let (n, pending) = queue::add(&ws, s)?;
                println!("queued {}: {n} runs, {pending} to run", s.display());
            }
        }
        QueueCommand::List => {
            let q = queue::list(&ws)?;
            println!("{} queued experiments", q.len());
            for e in q {
                println!("  {}", e.spec.display());
            }
        }
    }
    Ok(())
}

pub fn worker(a: &WorkerArgs) -> Result<bool> {
    let ws = workspace()?;
    let progress = Reporter::new().announcing_plans();
    let clock = Instant::now();
    let done = queue::drain(&ws, a.jobs, &|e| progress.event(e));
    progress.finish();
    let done = done?;
    let mut failed = 0;
    for d in &done {
        println!("{}:", d.spec.display());
        match &d.result {
            Ok(s) => {
                print_summary(s, clock.elapsed().as_secs_f64());
                failed += s.failed;
            }
            Err(e) => {
                eprintln!("  not run (left in the queue): {e}");
                failed += 1;
            }
        }
    }
    if done.is_empty() {
        println!("the queue is empty");
    }
    Ok(failed == 0)
}

pub fn experiment(c: &ExperimentCommand) -> Result<()> {
    let ws = workspace()?;
    match c {
        ExperimentCommand::Declare { spec, note } => {
            let (d, status) = gaitcast_runner::runner::declare(&ws, spec, note.as_deref())?;
            println!(
                "declaration {} of {} at {} ({} claims) written to {}",
                d.number,
                d.experiment,
                d.declared_at,
                d.claims.len(),
                gaitcast_layout::declarations_beside(spec).display()
            );
            print_claims(&status);
        }
        ExperimentCommand::Claims { experiment } => {
            let reg = super::registry::open_read()?;
            print_claims(&reg.claim_status(experiment.as_str())?);
        }
    }
    Ok(())
}

fn print_claims(status: &[gaitcast_registry::ClaimStatus]) {
    if status.is_empty() {
        println!("no claims recorded (run or declare the experiment first)");
    }
    for s in status {
        println!("  {}: {}", s.claim, s.describe());
    }
}
