//! The Slurm executor: the pending runs of an experiment as one `sbatch --array` job.
//!
//! A submission is a folder `registry/slurm/<submission>/` holding
//! - `manifest.json` ([`Manifest`]): the spec's absolute path and sha256, the code version, the
//!   workspace root and the ordered run ids, array task `i` executing `runs[i]`;
//! - `job.sh`, the batch script (its `#SBATCH` lines are the resources and options asked for);
//! - `logs/<job>_<task>.log`, each task's output.
//!
//! Each array task runs `gaitcast slurm-task <manifest> <index>`, which plans the spec again on
//! the compute node, checks that the spec and the run id are still what was submitted, and
//! executes exactly that run through the same claim / commit / index path as a local run (so a
//! run is never computed twice, a finished run is never touched, and a failed or preempted task
//! leaves the run failed or pending for the next submission; a task killed mid-training, by
//! pre-emption or its time limit, leaves its trainings' checkpoints in `registry/checkpoints/`,
//! and the next submission's task continues them after their last finished epoch). Submitting again only submits
//! runs that are neither done nor in flight in an earlier submission's live tasks.
//!
//! The registry must be on a filesystem every node sees (the runs are committed by rename, and
//! claims are leases on files there); the catalog is updated by the task that finished a run,
//! or by the next `gaitcast registry index` when it is busy.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::error::RunnerError;
use crate::runner::{Planned, Workspace};
use gaitcast_spec::RunPlan;

const MANIFEST: &str = "manifest.json";
const FORMAT: u32 = 1;

/// Resources of one array task. Defaults by architecture (see [`Resources::for_arch`]).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Resources {
    pub cpus: u32,
    pub mem_mb: u64,
    pub time_min: u64,
}

impl Resources {
    /// Sensible defaults measured on HuGaDB (a TCN run takes about 3 minutes on one core, the
    /// Transformer about 10 minutes per fold, a forest under a minute), with a wide margin:
    /// a task past its time is killed and its run retried by the next submission, which
    /// continues its trainings from their checkpoints.
    pub fn for_arch(arch: &str) -> Self {
        match arch {
            "transformer" => Self {
                cpus: 2,
                mem_mb: 4096,
                time_min: 240,
            },
            "random-forest" => Self {
                cpus: 1,
                mem_mb: 2048,
                time_min: 30,
            },
            _ => Self {
                cpus: 1,
                mem_mb: 2048,
                time_min: 60,
            },
        }
    }
}

/// What the user asks of the scheduler (from flags).
#[derive(Debug, Clone, Default)]
pub struct SlurmOptions {
    /// At most this many tasks run at once (`--array=…%N`).
    pub throttle: Option<usize>,
    pub partition: Option<String>,
    pub account: Option<String>,
    /// Overrides of the per-architecture defaults.
    pub cpus: Option<u32>,
    pub mem_mb: Option<u64>,
    pub time_min: Option<u64>,
    /// More `sbatch` options, passed as they are (`--qos=long`, `--constraint=avx512`).
    pub extra: Vec<String>,
    /// The `gaitcast` binary the tasks run (default: this process's own executable).
    pub gaitcast: Option<PathBuf>,
}

/// A submission's manifest: everything a task needs to find its run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub format: u32,
    pub experiment: String,
    /// Absolute path of the spec, read again by every task.
    pub spec: PathBuf,
    /// sha256 of the spec's text at submission: a task refuses a changed spec.
    pub spec_sha256: String,
    /// The workspace root (the folder holding `registry/` and `data/`).
    pub root: PathBuf,
    pub code_version: String,
    /// Array task `i` executes `runs[i]`.
    pub runs: Vec<String>,
    pub submitted_at: String,
    /// The scheduler's job id, once `sbatch` answered.
    pub job_id: Option<String>,
    /// What each array task asked for.
    #[serde(default)]
    pub resources: Option<Resources>,
}

/// The result of [`submit`].
#[derive(Debug, Clone)]
pub struct Submission {
    pub dir: PathBuf,
    pub job_id: String,
    pub runs: Vec<String>,
    /// Runs left out because an earlier submission's task for them is still live.
    pub in_flight: usize,
    /// Runs left out because they are done.
    pub done: usize,
}

fn sha256_hex(text: &str) -> String {
    hex::encode(Sha256::digest(text.as_bytes()))
}

fn slurm_dir(ws: &Workspace) -> PathBuf {
    ws.layout().slurm()
}

fn run_tool(program: &str, args: &[String]) -> Result<String, RunnerError> {
    let output = Command::new(program).args(args).output().map_err(|e| {
        RunnerError::Plan(format!(
            "slurm: could not start `{program}` ({e}); is Slurm installed and SLURM_CONF set?"
        ))
    })?;
    if !output.status.success() {
        return Err(RunnerError::Plan(format!(
            "slurm: `{program} {}` failed ({}): {}",
            args.join(" "),
            output.status,
            String::from_utf8_lossy(&output.stderr).trim()
        )));
    }
    Ok(String::from_utf8_lossy(&output.stdout).into_owned())
}

/// The submissions of an experiment, oldest first.
pub fn submissions(
    ws: &Workspace,
    experiment: &str,
) -> Result<Vec<(PathBuf, Manifest)>, RunnerError> {
    let dir = slurm_dir(ws);
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Ok(Vec::new());
    };
    let mut out = Vec::new();
    for entry in entries.flatten() {
        let path = entry.path().join(MANIFEST);
        let Ok(text) = std::fs::read_to_string(&path) else {
            continue;
        };
        let manifest: Manifest = serde_json::from_str(&text)
            .map_err(|e| RunnerError::Plan(format!("{}: {e}", path.display())))?;
        if manifest.experiment == experiment {
            out.push((entry.path(), manifest));
        }
    }
    out.sort_by(|a, b| a.1.submitted_at.cmp(&b.1.submitted_at).then(a.0.cmp(&b.0)));
    Ok(out)
}

/// The scheduler's state of every task of `job_id` it still knows, by array index
/// (`PENDING`, `RUNNING`, `COMPLETED`, `FAILED`, `CANCELLED`, `TIMEOUT`, `PREEMPTED`, …).
/// Empty when the scheduler has forgotten the job.
pub fn task_states(job_id: &str) -> Result<BTreeMap<usize, String>, RunnerError> {
    let output = Command::new("scontrol")
        .args(["-o", "show", "job", job_id])
        .output()
        .map_err(|e| RunnerError::Plan(format!("slurm: could not start `scontrol` ({e})")))?;
    if !output.status.success() {
        // "Invalid job id specified": the job is older than the controller remembers.
        return Ok(BTreeMap::new());
    }
    Ok(parse_task_states(&String::from_utf8_lossy(&output.stdout)))
}

/// Parses `scontrol -o show job` lines: one per array task, pending tasks folded into ranges
/// (`ArrayTaskId=3-7%2`, `ArrayTaskId=1,4`).
pub fn parse_task_states(text: &str) -> BTreeMap<usize, String> {
    let mut out = BTreeMap::new();
    for line in text.lines() {
        let field = |name: &str| {
            line.split_whitespace()
                .find_map(|w| w.strip_prefix(name).map(str::to_string))
        };
        let (Some(tasks), Some(state)) = (field("ArrayTaskId="), field("JobState=")) else {
            continue;
        };
        let tasks = tasks.split('%').next().unwrap_or_default();
        for part in tasks.split(',') {
            let (lo, hi) = part.split_once('-').unwrap_or((part, part));
            if let (Ok(lo), Ok(hi)) = (lo.parse::<usize>(), hi.parse::<usize>()) {
                for task in lo..=hi.min(lo + 100_000) {
                    out.insert(task, state.clone());
                }
            }
        }
    }
    out
}

/// True for a scheduler state in which the task may still run its run.
pub fn is_live(state: &str) -> bool {
    matches!(
        state,
        "PENDING"
            | "RUNNING"
            | "CONFIGURING"
            | "COMPLETING"
            | "SUSPENDED"
            | "REQUEUED"
            | "RESIZING"
    )
}

/// The runs of earlier submissions whose tasks are still live, with their job and task.
pub fn in_flight(
    ws: &Workspace,
    experiment: &str,
) -> Result<BTreeMap<String, (String, usize)>, RunnerError> {
    let mut out = BTreeMap::new();
    for (_, manifest) in submissions(ws, experiment)? {
        let Some(job) = &manifest.job_id else {
            continue;
        };
        for (task, state) in task_states(job)? {
            if is_live(&state)
                && let Some(run) = manifest.runs.get(task)
            {
                out.insert(run.clone(), (job.clone(), task));
            }
        }
    }
    Ok(out)
}

/// The batch script of a submission.
fn script(manifest_path: &Path, manifest: &Manifest, gaitcast: &Path) -> String {
    let quote = |p: &Path| format!("'{}'", p.display().to_string().replace('\'', "'\\''"));
    format!(
        "#!/bin/bash\n\
         # gaitcast submission for experiment {experiment}: array task i executes run i of\n\
         # {manifest}. Resources and options are on the sbatch command line (see the log).\n\
         set -euo pipefail\n\
         export RAYON_NUM_THREADS=\"${{SLURM_CPUS_PER_TASK:-1}}\"\n\
         cd {root}\n\
         exec {gaitcast} slurm-task {manifest} \"$SLURM_ARRAY_TASK_ID\"\n",
        experiment = manifest.experiment,
        root = quote(&manifest.root),
        gaitcast = quote(gaitcast),
        manifest = quote(manifest_path),
    )
}

/// Submits the pending runs of `planned` as one job array. Done runs and runs whose task in an
/// earlier submission is still live are left out; with nothing to submit, returns `Ok(None)`.
/// Successive halving ranks each bracket between rungs, which one-run array tasks cannot: the
/// rungs run here, in the submitting process, and the survivors go to the array, where each
/// continues from its rung checkpoint on the shared registry. The runs it stopped (none
/// without `sweep.halving`).
fn halving_first(
    ws: &Workspace,
    planned: &Planned,
    on_event: &crate::runner::OnProgress<'_>,
) -> Result<BTreeSet<String>, RunnerError> {
    let Some(h) = planned.spec.halving() else {
        return Ok(BTreeSet::new());
    };
    let (seqs, test) = crate::runner::load_data(planned)?;
    let data = crate::runner::run_data(planned, &seqs, test.as_deref());
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    Ok(crate::runner::halve(ws, planned, &data, h, cores, on_event)?.stopped)
}

pub fn submit(
    ws: &Workspace,
    planned: &Planned,
    options: &SlurmOptions,
    on_event: &crate::runner::OnProgress<'_>,
) -> Result<Option<Submission>, RunnerError> {
    let experiment = planned.spec.name().to_string();
    {
        // The experiment and its runs are known to the catalog from the submission on, and
        // runs finished by earlier tasks while the catalog was busy are indexed now.
        let mut reg = crate::runner::open_catalog(ws)?;
        reg.index_new()?;
        crate::runner::record_experiment(&mut reg, planned)?;
    }
    let live = in_flight(ws, &experiment)?;
    let stopped = halving_first(ws, planned, on_event)?;
    let not_done: Vec<&RunPlan> = planned
        .pending()
        .into_iter()
        .filter(|p| !stopped.contains(p.id.as_str()))
        .collect();
    let done = planned.selected().len() - not_done.len() - stopped.len();
    let pending: Vec<_> = not_done
        .iter()
        .copied()
        .filter(|plan| !live.contains_key(&plan.id.to_string()))
        .collect();
    let in_flight = not_done.len() - pending.len();
    if pending.is_empty() {
        return Ok(None);
    }
    // One array per submission: per model the spec's `resources:` over the architecture's
    // defaults, then the largest over the submission's models; flags override all.
    let models: BTreeSet<(&str, &str)> = pending
        .iter()
        .map(|p| (p.model.as_str(), p.spec.arch().name()))
        .collect();
    let defaults = models
        .iter()
        .map(|(model, arch)| {
            let base = Resources::for_arch(arch);
            match planned.spec.resources(model) {
                Some(r) => Resources {
                    cpus: r.cpus.unwrap_or(base.cpus),
                    mem_mb: r.mem_mb.unwrap_or(base.mem_mb),
                    time_min: r.time_min.unwrap_or(base.time_min),
                },
                None => base,
            }
        })
        .fold(
            Resources {
                cpus: 1,
                mem_mb: 0,
                time_min: 0,
            },
            |acc, r| Resources {
                cpus: acc.cpus.max(r.cpus),
                mem_mb: acc.mem_mb.max(r.mem_mb),
                time_min: acc.time_min.max(r.time_min),
            },
        );
    let resources = Resources {
        cpus: options.cpus.unwrap_or(defaults.cpus),
        mem_mb: options.mem_mb.unwrap_or(defaults.mem_mb),
        time_min: options.time_min.unwrap_or(defaults.time_min),
    };
    let root = std::fs::canonicalize(&ws.root).map_err(|e| RunnerError::io(&ws.root, e))?;
    let spec = std::fs::canonicalize(&planned.spec_path)
        .map_err(|e| RunnerError::io(&planned.spec_path, e))?;
    let submitted_at = gaitcast_registry::now_rfc3339();
    let stamp: String = submitted_at.chars().filter(char::is_ascii_digit).collect();
    let dir = slurm_dir(ws).join(format!("{stamp}-{}-{experiment}", std::process::id()));
    let logs = dir.join("logs");
    std::fs::create_dir_all(&logs).map_err(|e| RunnerError::io(&logs, e))?;
    let mut manifest = Manifest {
        format: FORMAT,
        experiment: experiment.clone(),
        spec,
        spec_sha256: sha256_hex(&planned.spec_yaml),
        root,
        code_version: ws.code_version.clone(),
        runs: pending.iter().map(|p| p.id.to_string()).collect(),
        submitted_at,
        job_id: None,
        resources: Some(resources.clone()),
    };
    let manifest_path = dir.join(MANIFEST);
    write_manifest(&manifest_path, &manifest)?;
    let gaitcast = match &options.gaitcast {
        Some(path) => path.clone(),
        None => std::env::current_exe()
            .map_err(|e| RunnerError::Plan(format!("slurm: this executable's path: {e}")))?,
    };
    let job_sh = dir.join("job.sh");
    std::fs::write(&job_sh, script(&manifest_path, &manifest, &gaitcast))
        .map_err(|e| RunnerError::io(&job_sh, e))?;
    let last = manifest.runs.len() - 1;
    let array = match options.throttle {
        Some(n) => format!("--array=0-{last}%{}", n.max(1)),
        None => format!("--array=0-{last}"),
    };
    let mut args = vec![
        "--parsable".to_string(),
        array,
        format!("--job-name=gaitcast-{experiment}"),
        format!("--cpus-per-task={}", resources.cpus),
        format!("--mem={}M", resources.mem_mb),
        format!("--time={}", resources.time_min),
        format!("--output={}", logs.join("%A_%a.log").display()),
        format!("--chdir={}", manifest.root.display()),
    ];
    if let Some(p) = &options.partition {
        args.push(format!("--partition={p}"));
    }
    if let Some(a) = &options.account {
        args.push(format!("--account={a}"));
    }
    args.extend(options.extra.iter().cloned());
    args.push(job_sh.display().to_string());
    let answer = run_tool("sbatch", &args)?;
    // `--parsable` prints `<job id>[;<cluster>]`.
    let job_id = answer
        .trim()
        .split(';')
        .next()
        .unwrap_or_default()
        .to_string();
    if job_id.is_empty() || !job_id.bytes().all(|b| b.is_ascii_digit()) {
        return Err(RunnerError::Plan(format!(
            "slurm: sbatch answered {answer:?}, not a job id"
        )));
    }
    manifest.job_id = Some(job_id.clone());
    write_manifest(&manifest_path, &manifest)?;
    Ok(Some(Submission {
        dir,
        job_id,
        runs: manifest.runs,
        in_flight,
        done,
    }))
}

fn write_manifest(path: &Path, manifest: &Manifest) -> Result<(), RunnerError> {
    let json = serde_json::to_vec_pretty(manifest).map_err(|e| RunnerError::Plan(e.to_string()))?;
    gaitcast_layout::fs::write_atomic(path, &json).map_err(|e| RunnerError::Write {
        path: e.path.clone(),
        message: e.to_string(),
    })
}

/// Reads a submission's manifest and the run id of array task `index`.
pub fn task_run(manifest_path: &Path, index: usize) -> Result<(Manifest, String), RunnerError> {
    let text =
        std::fs::read_to_string(manifest_path).map_err(|e| RunnerError::io(manifest_path, e))?;
    let manifest: Manifest = serde_json::from_str(&text)
        .map_err(|e| RunnerError::Plan(format!("{}: {e}", manifest_path.display())))?;
    if manifest.format != FORMAT {
        return Err(RunnerError::Plan(format!(
            "{}: manifest format {} (this gaitcast reads {FORMAT})",
            manifest_path.display(),
            manifest.format
        )));
    }
    let run = manifest.runs.get(index).cloned().ok_or_else(|| {
        RunnerError::Plan(format!(
            "{}: array task {index} has no run (the manifest lists {})",
            manifest_path.display(),
            manifest.runs.len()
        ))
    })?;
    Ok((manifest, run))
}

/// Checks that `planned` (the spec planned again on the node) is what `manifest` submitted.
pub fn check_task(manifest: &Manifest, planned: &Planned, run: &str) -> Result<(), RunnerError> {
    if sha256_hex(&planned.spec_yaml) != manifest.spec_sha256 {
        return Err(RunnerError::Plan(format!(
            "slurm task: {} changed since it was submitted at {}: submit again",
            manifest.spec.display(),
            manifest.submitted_at
        )));
    }
    if !planned.runs.iter().any(|p| p.id.to_string() == run) {
        return Err(RunnerError::Plan(format!(
            "slurm task: run {run} is no longer in the plan of {} (code {} submitted, data or code changed since): submit again",
            manifest.spec.display(),
            manifest.code_version
        )));
    }
    Ok(())
}

/// Cancels every live task of the experiment's submissions; returns the job ids cancelled.
pub fn cancel(ws: &Workspace, experiment: &str) -> Result<Vec<String>, RunnerError> {
    let mut cancelled = Vec::new();
    for (_, manifest) in submissions(ws, experiment)? {
        let Some(job) = manifest.job_id else { continue };
        if task_states(&job)?.values().any(|s| is_live(s)) {
            run_tool("scancel", std::slice::from_ref(&job))?;
            cancelled.push(job);
        }
    }
    Ok(cancelled)
}

/// Where a run stands, for `gaitcast status`.
#[derive(Debug, Clone, PartialEq)]
pub struct RunStatusLine {
    pub run_id: String,
    pub model: String,
    pub user: Option<String>,
    /// `done`, `failed`, `running`, `pending`.
    pub state: &'static str,
    /// The scheduler's state of the newest task for this run, if any submission has one.
    pub scheduler: Option<String>,
    /// `<job>_<task>` of that task.
    pub task: Option<String>,
    pub log: Option<PathBuf>,
}

/// Every run of `planned` with its state in the registry and the scheduler.
pub fn status(ws: &Workspace, planned: &Planned) -> Result<Vec<RunStatusLine>, RunnerError> {
    let mut newest: BTreeMap<String, (String, usize, PathBuf)> = BTreeMap::new();
    let mut states: BTreeMap<String, BTreeMap<usize, String>> = BTreeMap::new();
    for (dir, manifest) in submissions(ws, planned.spec.name())? {
        let Some(job) = &manifest.job_id else {
            continue;
        };
        states.insert(job.clone(), task_states(job)?);
        for (task, run) in manifest.runs.iter().enumerate() {
            let log = dir.join("logs").join(format!("{job}_{task}.log"));
            newest.insert(run.clone(), (job.clone(), task, log));
        }
    }
    let runs = ws.layout().runs();
    Ok(planned
        .runs
        .iter()
        .map(|plan| {
            let id = plan.id.to_string();
            let task = newest.get(&id);
            let scheduler =
                task.and_then(|(job, t, _)| states.get(job).and_then(|s| s.get(t)).cloned());
            let record = gaitcast_registry::RunRecord::read(&runs.join(&id)).ok();
            let state = match record.map(|r| r.status) {
                Some(status) => status.as_str(),
                _ if scheduler.as_deref() == Some("RUNNING") => "running",
                _ => "pending",
            };
            RunStatusLine {
                run_id: id,
                model: plan.model.clone(),
                user: match &plan.fold {
                    gaitcast_spec::FoldSpec::LeaveOneUserOut { test_user } => {
                        Some(test_user.clone())
                    }
                    _ => None,
                },
                state,
                scheduler,
                task: task.map(|(job, t, _)| format!("{job}_{t}")),
                log: task.map(|(_, _, log)| log.clone()).filter(|l| l.is_file()),
            }
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_scontrol_array_lines() {
        let text = "JobId=12 ArrayJobId=10 ArrayTaskId=2 JobName=g JobState=RUNNING Reason=None\n\
                    JobId=10 ArrayJobId=10 ArrayTaskId=3-5%2 JobState=PENDING Reason=JobArrayTaskLimit\n\
                    JobId=11 ArrayJobId=10 ArrayTaskId=0 JobState=COMPLETED Reason=None\n\
                    JobId=13 ArrayJobId=10 ArrayTaskId=7,9 JobState=PENDING Reason=None\n\
                    garbage line\n";
        let states = parse_task_states(text);
        assert_eq!(states.get(&0).map(String::as_str), Some("COMPLETED"));
        assert_eq!(states.get(&2).map(String::as_str), Some("RUNNING"));
        for t in [3, 4, 5, 7, 9] {
            assert_eq!(
                states.get(&t).map(String::as_str),
                Some("PENDING"),
                "task {t}"
            );
        }
        assert!(!states.contains_key(&1) && !states.contains_key(&6) && !states.contains_key(&8));
    }

    #[test]
    fn live_states() {
        assert!(is_live("PENDING") && is_live("RUNNING"));
        for dead in [
            "COMPLETED",
            "FAILED",
            "CANCELLED",
            "TIMEOUT",
            "PREEMPTED",
            "NODE_FAIL",
            "OUT_OF_MEMORY",
        ] {
            assert!(!is_live(dead), "{dead}");
        }
    }

    #[test]
    fn a_task_outside_the_manifest_is_refused_with_the_count() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join(MANIFEST);
        let manifest = Manifest {
            format: FORMAT,
            experiment: "e".into(),
            spec: "/x.yaml".into(),
            spec_sha256: "00".into(),
            root: "/".into(),
            code_version: "v".into(),
            runs: vec!["a".into(), "b".into()],
            submitted_at: "2026-01-01T00:00:00Z".into(),
            job_id: Some("7".into()),
            resources: None,
        };
        write_manifest(&path, &manifest).expect("write");
        let (read, run) = task_run(&path, 1).expect("task 1");
        assert_eq!((read, run.as_str()), (manifest, "b"));
        let error = task_run(&path, 2).expect_err("no task 2").to_string();
        assert!(
            error.contains("array task 2") && error.contains("lists 2"),
            "{error}"
        );
    }

    #[test]
    fn the_script_runs_one_task_from_the_manifest_in_the_root() {
        let manifest = Manifest {
            format: FORMAT,
            experiment: "e".into(),
            spec: "/w/experiments/e.yaml".into(),
            spec_sha256: "00".into(),
            root: "/w/it's here".into(),
            code_version: "v".into(),
            runs: vec!["a".into()],
            submitted_at: "t".into(),
            job_id: None,
            resources: None,
        };
        let text = script(
            Path::new("/w/registry/slurm/s/manifest.json"),
            &manifest,
            Path::new("/bin/gaitcast"),
        );
        assert!(text.contains("cd '/w/it'\\''s here'"), "{text}");
        assert!(
            text.contains("exec '/bin/gaitcast' slurm-task '/w/registry/slurm/s/manifest.json' \"$SLURM_ARRAY_TASK_ID\""),
            "{text}"
        );
    }
}
