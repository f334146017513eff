//! Where every run of every experiment stands now, read from the registry's files alone (spec
//! copies and their side files, run folders, claims, checkpoints): never the catalog, so a
//! reader is not held up by a writer's lock and sees a run the moment it commits. What
//! `gaitcast serve` lists.
//!
//! A run is `done` or `failed` when its folder holds a `run.json` saying so, `running` while a
//! worker holds a live claim on it ([`crate::claims::live_claim`]), and `pending` otherwise. A
//! running run's progress is its claim's age and how long ago a training last wrote its
//! per-epoch checkpoint.

use std::path::Path;
use std::time::SystemTime;

use gaitcast_layout::RegistryLayout;
use gaitcast_registry::RunRecord;

use crate::claims;
use crate::error::RunnerError;

/// One run's state.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveRun {
    pub run_id: String,
    /// `done`, `failed`, `stopped`, `running` or `pending`.
    pub state: &'static str,
    /// From `run.json` (a finished run): model, held-out user, seed, wall time, CPU time and
    /// peak memory, the error of a failed run.
    pub record: Option<RunRecord>,
    /// A running run: the worker's host and pid and when it claimed the run.
    pub worker: Option<claims::ClaimInfo>,
    /// A running run: seconds since a training last wrote a checkpoint, and how many trainings
    /// have one.
    pub checkpoint_age_s: Option<f64>,
    pub checkpoints: usize,
}

/// One experiment's runs.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveExperiment {
    pub name: String,
    pub spec_path: Option<String>,
    pub added_at: Option<String>,
    pub runs: Vec<LiveRun>,
}

/// Every experiment of the registry at `registry` with the state of each of its runs.
pub fn experiments(registry: &Path) -> Result<Vec<LiveExperiment>, RunnerError> {
    let layout = RegistryLayout::new(registry);
    let planned = gaitcast_registry::planned_experiments(registry)?;
    Ok(planned
        .into_iter()
        .map(|e| LiveExperiment {
            runs: e.runs.iter().map(|id| run(&layout, id)).collect(),
            name: e.name,
            spec_path: e.spec_path,
            added_at: e.added_at,
        })
        .collect())
}

/// One run's state (see the module docs).
pub fn run(layout: &RegistryLayout, id: &str) -> LiveRun {
    let record = RunRecord::read(&layout.run(id)).ok();
    let worker = match &record {
        Some(_) => None,
        None => claims::live_claim(layout, id),
    };
    let state = match (&record, &worker) {
        (Some(r), _) => r.status.as_str(),
        (None, Some(_)) => "running",
        (None, None) => "pending",
    };
    let (checkpoints, newest) = if state == "running" {
        checkpoint_files(&layout.run_checkpoints(id))
    } else {
        (0, None)
    };
    LiveRun {
        run_id: id.to_owned(),
        state,
        record,
        worker,
        checkpoint_age_s: newest.and_then(|t| {
            SystemTime::now()
                .duration_since(t)
                .ok()
                .map(|d| d.as_secs_f64())
        }),
        checkpoints,
    }
}

/// The checkpoint files of a run's folder and the newest one's modification time.
fn checkpoint_files(dir: &Path) -> (usize, Option<SystemTime>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return (0, None);
    };
    let times: Vec<SystemTime> = entries
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().ends_with(".ckpt"))
        .filter_map(|e| e.metadata().ok()?.modified().ok())
        .collect();
    (times.len(), times.into_iter().max())
}
