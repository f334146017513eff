//! Planning an experiment against the registry, and executing its pending runs.
//!
//! A run's folder is written under `runs/.tmp-<id>-<pid>/` and renamed to `runs/<id>/` when
//! complete, so a reader never sees half a run. A run is *done* when `runs/<id>/run.json` says
//! so; planning again skips done runs. A worker claims a run with `claims/<id>` (created
//! exclusively, holding its pid); a claim or a temporary folder left by a dead process is
//! taken over, so a sweep killed mid-run resumes with nothing lost or duplicated.

use crate::claims;
use crate::day0::Day0Store;
use crate::error::RunnerError;
use crate::execute::{RunData, execute_in};
use crate::progress::{Progress, RunEvent, RunSummary, SkipReason};
use crate::results::{RunIdentity, RunResults};
use gaitcast_data::{Dataset, Sequence};
use gaitcast_layout::{LayoutError, RegistryLayout, fs};
use gaitcast_registry::{Registry, RunRecord, RunStatus};
use gaitcast_spec::{
    DatasetFacts, DeltaSource, Edge, FoldSpec, PlanContext, Protocol, RunPlan, RunProtocol, Spec,
};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

/// Where things are.
#[derive(Debug, Clone)]
pub struct Workspace {
    /// The folder dataset paths in specs are relative to (the checkout root).
    pub root: PathBuf,
    /// The registry folder (`registry/`).
    pub registry: PathBuf,
    /// Part of every run id: results of another code version are not reused.
    pub code_version: String,
}

/// The code version runs are computed with: the workspace version, or `GAITCAST_CODE_VERSION`.
pub fn code_version() -> String {
    std::env::var("GAITCAST_CODE_VERSION")
        .unwrap_or_else(|_| format!("gaitcast {}", env!("CARGO_PKG_VERSION")))
}

impl Workspace {
    /// The checkout at `root`, its registry under `root/registry`.
    pub fn at(root: impl Into<PathBuf>) -> Self {
        let root = root.into();
        Self {
            registry: gaitcast_layout::Checkout::new(&root).registry(),
            root,
            code_version: code_version(),
        }
    }

    /// The registry's on-disk layout: where every folder and file of it lives.
    pub fn layout(&self) -> RegistryLayout {
        RegistryLayout::new(&self.registry)
    }
}

/// Runs `worker` on `jobs` threads (at least one) and waits for them all: the first error, or a
/// panic, is the result. The pool of `execute_pending` and of successive halving's rungs.
pub(crate) fn in_workers(
    jobs: usize,
    worker: impl Fn() -> Result<(), RunnerError> + Sync,
) -> Result<(), RunnerError> {
    let results: Vec<Result<(), RunnerError>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..jobs.max(1)).map(|_| s.spawn(&worker)).collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err(RunnerError::Plan("a worker panicked".into())))
            })
            .collect()
    });
    results.into_iter().collect::<Result<Vec<()>, _>>()?;
    Ok(())
}

/// A failed file-system step of the layout, as the runner reports it.
pub(crate) fn layout_error(e: LayoutError) -> RunnerError {
    RunnerError::Write {
        message: format!("{}: {}", e.what, e.source),
        path: e.path,
    }
}

/// Facts of a dataset from its manifest.
pub fn facts(ds: &Dataset) -> DatasetFacts {
    let m = &ds.manifest;
    let mut per_user = std::collections::BTreeMap::new();
    for s in &m.sequences {
        *per_user.entry(s.user.clone()).or_insert(0usize) += 1;
    }
    DatasetFacts {
        fingerprint: m.fingerprint.clone(),
        features: m.feature_names(),
        users: m.users(),
        min_sequence_len: m.sequences.iter().map(|s| s.samples).min().unwrap_or(0),
        sequences_per_user: per_user,
        sequences: m
            .sequences
            .iter()
            .map(|s| gaitcast_spec::SequenceFacts {
                id: s.id.clone(),
                user: s.user.clone(),
                class_samples: s.class_samples.clone(),
            })
            .collect(),
    }
}

/// An experiment planned against the registry.
pub struct Planned {
    pub spec: Spec,
    pub spec_path: PathBuf,
    pub spec_yaml: String,
    pub dataset: Dataset,
    pub test_dataset: Option<Dataset>,
    pub runs: Vec<RunPlan>,
    pub done: BTreeSet<String>,
    /// The models whose runs execute (`gaitcast run --models`); `None`: all of them. The
    /// experiment still records every run it plans, so the others run later, and an
    /// experiment's readers (δ, the report) see which of its runs are missing.
    pub models: Option<BTreeSet<String>>,
}

impl Planned {
    /// The runs that execute and are not done.
    pub fn pending(&self) -> Vec<&RunPlan> {
        self.selected()
            .into_iter()
            .filter(|r| !self.done.contains(r.id.as_str()))
            .collect()
    }

    /// The runs of the selected models (every run without a selection).
    pub fn selected(&self) -> Vec<&RunPlan> {
        self.runs.iter().filter(|r| self.selects(r)).collect()
    }

    /// Whether `run` is of a selected model.
    pub fn selects(&self, run: &RunPlan) -> bool {
        self.models
            .as_ref()
            .is_none_or(|models| models.contains(&run.model))
    }

    /// Executes only the runs of `models`, names of the spec's models. A name the spec does
    /// not have is an error that lists the names it has.
    pub fn select_models(&mut self, models: &[String]) -> Result<(), RunnerError> {
        let known: BTreeSet<&str> = self.spec.models().iter().map(|m| m.name.as_str()).collect();
        if let Some(unknown) = models.iter().find(|m| !known.contains(m.as_str())) {
            return Err(RunnerError::Plan(format!(
                "{}: --models names {unknown:?}, which is not a model of the spec; its models \
                 are {}",
                self.spec_path.display(),
                known.into_iter().collect::<Vec<_>>().join(", ")
            )));
        }
        self.models = Some(models.iter().cloned().collect());
        Ok(())
    }
}

/// Ids of the complete runs whose `run.json` says done (read from the folders, not DuckDB):
/// [`gaitcast_registry::done_runs`], the one definition.
pub fn done_runs(ws: &Workspace) -> BTreeSet<String> {
    gaitcast_registry::done_runs(&ws.layout())
}

/// δ of a finished target-window experiment for a self-labelling spec that takes it from
/// there: [`Registry::delta`] over the experiment's own runs (`experiment_runs`, shared runs
/// included) on its first network model. An experiment without target-window results is an
/// error naming it.
pub fn delta_of(ws: &Workspace, experiment: &str) -> Result<i64, RunnerError> {
    // A snapshot, not the catalog file: the caller may hold the catalog for writing.
    let (reg, _) = Registry::snapshot(&ws.registry)?;
    let delta = reg.delta(experiment, None)?;
    // δ enters the self-labelling runs' ids: it is read from the model's whole curve, never
    // from the part of it that has run so far (which could move as the rest finishes).
    let stored = RegistryLayout::new(&ws.registry)
        .experiments()
        .join(format!("{experiment}.yaml"));
    if let Ok(spec) = Spec::load(&stored)
        && matches!(spec.protocol(), Protocol::CrossValidation)
    {
        let planned = plan(ws, &stored).map_err(|e| {
            RunnerError::Plan(format!(
                "δ from experiment {experiment:?}: its spec as registered ({}) does not plan here, \
                 so δ's curve cannot be checked whole: {e}",
                stored.display()
            ))
        })?;
        let of_model = planned
            .runs
            .iter()
            .filter(|r| r.model == delta.model)
            .count();
        if delta.runs < of_model {
            let spec_path = reg
                .experiment(experiment)?
                .and_then(|e| e.spec_path)
                .unwrap_or_else(|| stored.display().to_string());
            return Err(RunnerError::Plan(format!(
                "δ from experiment {experiment:?}: its model {:?} has {} of its {of_model} runs \
                 done, and δ is chosen on the whole curve: run them first (`gaitcast run {} \
                 --models {}`)",
                delta.model, delta.runs, spec_path, delta.model
            )));
        }
    }
    Ok(delta.offset)
}

/// Loads, validates and plans `spec_path`, marking the runs already done.
pub fn plan(ws: &Workspace, spec_path: &Path) -> Result<Planned, RunnerError> {
    let spec = Spec::load(spec_path)?;
    let spec_yaml =
        std::fs::read_to_string(spec_path).map_err(|e| RunnerError::io(spec_path, e))?;
    let dataset = Dataset::open(ws.root.join(&spec.dataset().path))?;
    let test_dataset = spec
        .test_dataset()
        .map(|t| Dataset::open(ws.root.join(&t.path)))
        .transpose()?;
    if let Some(t) = &test_dataset
        && t.manifest.name == dataset.manifest.name
    {
        return Err(RunnerError::Plan(format!(
            "{}: test-dataset `{}` has the same name as dataset `{}`: metric rows key users by \
             dataset name, so the two would collide (rename one dataset's folder)",
            spec_path.display(),
            t.manifest.name,
            dataset.manifest.name
        )));
    }
    let data_facts = facts(&dataset);
    let test_facts = test_dataset.as_ref().map(facts);
    let delta = match spec.protocol() {
        Protocol::SelfLabellingDays(d) => match &d.delta {
            DeltaSource::FromExperiment(name) => Some(delta_of(ws, name)?),
            DeltaSource::Offset(_) | DeltaSource::Day0Validation => None,
        },
        Protocol::CrossValidation => None,
    };
    let mut ctx = PlanContext::new(&data_facts, &ws.code_version);
    ctx.test_data = test_facts.as_ref();
    ctx.delta = delta;
    let runs = spec.plan(&ctx)?;
    let done = done_runs(ws);
    Ok(Planned {
        spec,
        spec_path: spec_path.to_path_buf(),
        spec_yaml,
        dataset,
        test_dataset,
        runs,
        done,
        models: None,
    })
}

mod halving;
mod pending;
mod run;
pub(crate) use halving::halve;
pub use halving::{HalvingReport, rung_loss, rungs, survivors};
pub use pending::*;
pub use run::*;

#[cfg(test)]
mod tests {
    use super::*;

    /// Any pid: staging folders are judged by their run's claim, not by a pid.
    const ALIVE: u32 = 1;

    fn workspace() -> (tempfile::TempDir, Workspace) {
        let dir = tempfile::tempdir().expect("tempdir");
        let ws = Workspace::at(dir.path());
        (dir, ws)
    }

    #[test]
    fn only_staging_folders_of_runs_without_a_live_claim_are_cleaned() {
        let (_dir, ws) = workspace();
        let layout = ws.layout();
        let held = layout.run_staging("a", ALIVE);
        let orphan = layout.run_staging("b", ALIVE);
        let garbled = layout.runs().join(".tmp-c");
        let complete = layout.run("d");
        for dir in [&held, &orphan, &garbled, &complete] {
            std::fs::create_dir_all(dir).expect("mkdir");
        }
        let claim = claims::try_claim(&layout, "a", claims::DEFAULT_LEASE)
            .expect("claim")
            .expect("free");
        clean_stale(&ws);
        assert!(held.is_dir(), "its run is claimed: someone is writing it");
        assert!(!orphan.exists());
        assert!(!garbled.exists());
        assert!(complete.is_dir());
        drop(claim);
    }

    #[test]
    fn done_runs_are_complete_folders_whose_run_json_says_done() {
        let (dir, ws) = workspace();
        let layout = ws.layout();
        let write = |dir: PathBuf, id: &str, status: &str| {
            std::fs::create_dir_all(&dir).expect("mkdir");
            let json = format!(
                r#"{{"run_id":"{id}","experiment":"e","model":"m","arch":"tcn",
                "protocol":"cross-validation","status":"{status}","error":"x"}}"#
            );
            std::fs::write(dir.join(RegistryLayout::RUN_JSON), json).expect("write");
        };
        write(layout.run("r-done"), "r-done", "done");
        write(layout.run("r-failed"), "r-failed", "failed");
        write(layout.run_staging("r-half", ALIVE), "r-half", "done");
        write(layout.run("r-renamed"), "r-other", "done");
        assert!(done_runs(&Workspace::at(dir.path().join("none"))).is_empty());
        assert_eq!(
            done_runs(&ws).into_iter().collect::<Vec<_>>(),
            ["r-done"],
            "not failed, not being written, not a folder whose run.json names another run"
        );
    }
}
