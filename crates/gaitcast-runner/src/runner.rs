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
            registry: root.join("registry"),
            root,
            code_version: code_version(),
        }
    }

    /// The registry's on-disk layout: where every folder and file of it lives.
    pub fn layout(&self) -> RegistryLayout {
        RegistryLayout::new(&self.registry)
    }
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

/// What happened to one run.
#[derive(Debug, Clone)]
pub enum Outcome {
    /// Done and committed: what its registry rows say, in one line's worth.
    Done(Box<RunSummary>),
    Failed {
        error: String,
    },
    /// Another live worker holds its claim (or took it over before this one could commit).
    Skipped,
    /// Found done once claimed: another worker finished it after it was planned here.
    AlreadyDone,
}

/// The caller's view of an execution: every [`Progress`] event, from any worker thread.
pub type OnProgress<'f> = dyn Fn(Progress<'_>) + Sync + 'f;

/// Reports how a run ended: [`Progress::RunFinished`], `RunFailed` or `RunSkipped`.
fn report_outcome(
    on_event: &OnProgress<'_>,
    plan: &RunPlan,
    index: usize,
    pending: usize,
    outcome: &Outcome,
    seconds: f64,
) {
    on_event(match outcome {
        Outcome::Done(summary) => Progress::RunFinished {
            plan,
            index,
            pending,
            summary: summary.as_ref(),
        },
        Outcome::Failed { error } => Progress::RunFailed {
            plan,
            index,
            pending,
            error,
            seconds,
        },
        Outcome::Skipped => Progress::RunSkipped {
            plan,
            index,
            pending,
            reason: SkipReason::HeldElsewhere,
        },
        Outcome::AlreadyDone => Progress::RunSkipped {
            plan,
            index,
            pending,
            reason: SkipReason::AlreadyDone,
        },
    });
}

/// Removes staging folders of runs nobody holds a live claim on (their worker died or was
/// killed mid-run): a worker only writes a staging folder while it holds the run's claim.
pub fn clean_stale(ws: &Workspace) {
    let layout = ws.layout();
    let Ok(entries) = std::fs::read_dir(layout.runs()) else {
        return;
    };
    let lease = claims::lease();
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        if !name.starts_with(RegistryLayout::TMP_RUN_PREFIX) {
            continue;
        }
        // A staging folder whose name carries no run id cannot be anyone's: removed too.
        let live = RegistryLayout::parse_run_staging(&name)
            .is_some_and(|(id, _)| claims::is_claimed(&layout, id, lease));
        if !live {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
    // Checkpoints of runs that are done (their worker ended between the commit and removing
    // them); an unfinished run's are kept for whoever runs it next.
    if let Ok(entries) = std::fs::read_dir(layout.checkpoints()) {
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().to_string();
            if is_done(ws, &name) {
                let _ = std::fs::remove_dir_all(e.path());
            }
        }
    }
}

/// The runs to run of `planned` that have training checkpoints (an earlier execution was
/// interrupted in them): they continue after their trainings' last finished epochs.
pub fn checkpointed<'p>(ws: &Workspace, planned: &'p Planned) -> Vec<&'p RunPlan> {
    let layout = ws.layout();
    planned
        .pending()
        .into_iter()
        .filter(|r| {
            std::fs::read_dir(layout.run_checkpoints(r.id.as_str()))
                .is_ok_and(|mut d| d.next().is_some())
        })
        .collect()
}

/// One line of the execution log (`registry/executions.jsonl`).
fn log_execution(ws: &Workspace, run_id: &str, event: &str, claim: &claims::Claim) {
    let line = serde_json::json!({
        "run_id": run_id,
        "event": event,
        "host": claim.info().host,
        "pid": claim.info().pid,
        "token": claim.info().token,
        "at": gaitcast_registry::now_rfc3339(),
    });
    // The log is an audit trail; a failure to append never fails a run.
    let _ = fs::append_line(&ws.layout().executions_log(), &line.to_string());
}

/// Opens the catalog for writing, waiting while another process holds it (workers, tasks
/// and `query` snapshots hold it for moments): up to about 30 s, then the lock error.
pub fn open_catalog(ws: &Workspace) -> Result<Registry, RunnerError> {
    let mut wait = std::time::Duration::from_millis(25);
    let deadline = Instant::now() + std::time::Duration::from_secs(30);
    loop {
        match Registry::open(&ws.registry) {
            Err(gaitcast_registry::RegistryError::Locked { .. }) if Instant::now() < deadline => {
                std::thread::sleep(wait);
                wait = (wait * 2).min(std::time::Duration::from_millis(1000));
            }
            other => return Ok(other?),
        }
    }
}

/// True when run `id`'s complete folder says done.
fn is_done(ws: &Workspace, id: &str) -> bool {
    RunRecord::read(&ws.layout().run(id)).is_ok_and(|r| r.status == RunStatus::Done)
}

/// A run's fold as the `runs` row names it, and its held-out user (leave-one-user-out).
fn fold_of(plan: &RunPlan) -> (String, Option<String>) {
    match &plan.fold {
        gaitcast_spec::FoldSpec::LeaveOneUserOut { test_user } => {
            (format!("loso-{test_user}"), Some(test_user.clone()))
        }
        gaitcast_spec::FoldSpec::KFold { k, index, .. } => (format!("kfold-{index}-of-{k}"), None),
        gaitcast_spec::FoldSpec::Explicit { .. } => ("explicit".to_string(), None),
    }
}

/// The summary of a finished run from the rows it wrote (the same values the registry
/// indexes) and its wall time.
fn summarize(plan: &RunPlan, results: &RunResults, wall_s: f64) -> RunSummary {
    let auroc0: Vec<f64> = results
        .metrics
        .iter()
        .filter(|m| m.metric == "auroc" && m.class == "macro" && m.offset == 0)
        .filter_map(|m| m.value)
        .collect();
    // A self-labelling run scores each day instead of a fold's test users.
    let days: Vec<f64> = results.days.iter().filter_map(|d| d.auroc).collect();
    let pick = if auroc0.is_empty() { days } else { auroc0 };
    let fits = &results.fits;
    let (fold, user) = fold_of(plan);
    RunSummary {
        run_id: plan.id.to_string(),
        experiment: plan.experiment.clone(),
        model: plan.model.clone(),
        arch: plan.spec.arch().name().to_string(),
        fold,
        user,
        seed: plan.seed,
        // A forest has one "epoch" row in its log but no epochs to speak of.
        epochs: plan
            .spec
            .training()
            .map(|_| fits.iter().map(|f| f.epochs_run.max(0) as usize).sum()),
        best_val_loss: fits.last().and_then(|f| f.val_loss),
        auroc_offset: 0,
        auroc: (!pick.is_empty()).then(|| pick.iter().sum::<f64>() / pick.len() as f64),
        // Only a fit with a check (a network's: it has a chance loss) can be judged.
        learned: fits
            .iter()
            .any(|f| f.chance_loss.is_some())
            .then(|| fits.iter().all(|f| f.learned)),
        not_learned: fits
            .iter()
            .filter(|f| !f.learned)
            .map(|f| format!("day {}: {}", f.day, f.reasons))
            .collect(),
        wall_s,
    }
}

fn record(
    planned: &Planned,
    plan: &RunPlan,
    status: RunStatus,
    error: Option<String>,
    started: &str,
    wall_s: f64,
) -> RunRecord {
    let (protocol, arm) = match &plan.protocol {
        RunProtocol::CrossValidation => ("cross-validation", None),
        RunProtocol::SelfLabellingDays { arm, .. } => ("self-labelling-days", Some(arm.kind())),
    };
    let (fold, test_user) = fold_of(plan);
    RunRecord {
        run_id: plan.id.to_string(),
        experiment: plan.experiment.clone(),
        model: plan.model.clone(),
        arch: plan.spec.arch().name().to_string(),
        protocol: protocol.to_string(),
        fold: Some(fold),
        user: test_user,
        seed: Some(plan.seed),
        arm,
        day: None,
        params: plan.config.clone(),
        dataset: Some(planned.spec.dataset().path.clone()),
        dataset_fingerprint: Some(planned.dataset.manifest.fingerprint.clone()),
        code_version: None,
        status,
        error,
        started_at: Some(started.to_string()),
        finished_at: Some(gaitcast_registry::now_rfc3339()),
        wall_s: Some(wall_s),
    }
}

/// Executes one run and writes its folder atomically. Never panics on a failing run: the
/// error is recorded in `run.json`.
fn run_one(
    ws: &Workspace,
    planned: &Planned,
    plan: &RunPlan,
    data: &RunData<'_>,
    claim: &claims::Claim,
    progress: &mut dyn FnMut(RunEvent<'_>),
) -> Result<Outcome, RunnerError> {
    let id = plan.id.to_string();
    let layout = ws.layout();
    fs::create_dir_all(&layout.runs()).map_err(layout_error)?;
    let tmp = layout.run_staging(&id, std::process::id());
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(|e| RunnerError::io(&tmp, e))?;
    }
    std::fs::create_dir_all(&tmp).map_err(|e| RunnerError::io(&tmp, e))?;
    let started = gaitcast_registry::now_rfc3339();
    let clock = Instant::now();
    // A self-labelling day 0 is trained once per new user and shared through the registry.
    let day0 = Day0Store::new(
        layout.clone(),
        &planned.dataset.manifest.fingerprint,
        &ws.code_version,
    );
    // Every training writes its state after each epoch, so a run that was interrupted (a
    // killed worker, a pre-empted job) continues after its trainings' last epochs.
    let checkpoints = layout.run_checkpoints(&id);
    let result = execute_in(plan, data, Some(&day0), Some(&checkpoints), progress).and_then(
        |(results, fitted)| {
            results.write(
                &tmp,
                &RunIdentity {
                    run_id: &id,
                    experiment: &plan.experiment,
                    model: &plan.model,
                },
            )?;
            fitted.save(tmp.join("model"))?;
            Ok(results)
        },
    );
    let wall = clock.elapsed().as_secs_f64();
    let (outcome, rec) = match result {
        Ok(results) => (
            Outcome::Done(Box::new(summarize(plan, &results, wall))),
            record(planned, plan, RunStatus::Done, None, &started, wall),
        ),
        Err(e) => {
            let msg = e.to_string();
            // A failed run keeps only its description; partial results are not kept.
            let _ = std::fs::remove_dir_all(&tmp);
            std::fs::create_dir_all(&tmp).map_err(|e| RunnerError::io(&tmp, e))?;
            (
                Outcome::Failed { error: msg.clone() },
                record(planned, plan, RunStatus::Failed, Some(msg), &started, wall),
            )
        }
    };
    let mut rec = rec;
    rec.code_version = Some(ws.code_version.clone());
    let json = serde_json::to_string_pretty(&rec).map_err(|e| RunnerError::Plan(e.to_string()))?;
    let run_json = tmp.join(gaitcast_registry::RUN_JSON);
    std::fs::write(&run_json, json).map_err(|e| RunnerError::io(&run_json, e))?;
    let dest = layout.run(&id);
    // Exactly one commit per run: not if another worker took the claim over (this one was
    // suspended past its lease) or a finished folder is there (a finished run is never removed).
    if !claim.still_held() || is_done(ws, &id) {
        let _ = std::fs::remove_dir_all(&tmp);
        log_execution(ws, &id, "discard", claim);
        return Ok(Outcome::Skipped);
    }
    let aside = layout.run_staging(&format!("replaced-{id}"), std::process::id());
    if dest.exists() {
        // Only a failed run's folder gets here: moved aside whole, removed after the commit.
        std::fs::rename(&dest, &aside).map_err(|e| RunnerError::io(&dest, e))?;
    }
    // Every file and folder fsynced, then one rename: a crash leaves the staging folder (taken
    // over by the next run) or the whole run, never a run folder with half its files.
    fs::commit_dir(&tmp, &dest).map_err(layout_error)?;
    let _ = std::fs::remove_dir_all(&aside);
    // A staging folder of this run left by a worker that died in it is nobody's now.
    if let Ok(entries) = std::fs::read_dir(layout.runs()) {
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if RegistryLayout::parse_run_staging(&name).is_some_and(|(run, _)| run == id) {
                let _ = std::fs::remove_dir_all(e.path());
            }
        }
    }
    log_execution(ws, &id, "commit", claim);
    // The run's folder holds what its trainings ended with: their checkpoints are done with.
    let _ = std::fs::remove_dir_all(&checkpoints);
    Ok(outcome)
}

/// Where a run stands among the runs one execution takes on.
#[derive(Clone, Copy)]
struct Slot {
    index: usize,
    pending: usize,
}

/// Claims and executes one run, then indexes it: `Skipped` when another worker holds a live
/// claim, `AlreadyDone` when it is done by the time the claim is held. Reports
/// [`Progress::RunStarted`] once the claim is held, then the run's own events.
fn claim_and_run(
    ws: &Workspace,
    planned: &Planned,
    plan: &RunPlan,
    data: &RunData<'_>,
    catalog: &Mutex<()>,
    slot: Slot,
    on_event: &OnProgress<'_>,
) -> Result<Outcome, RunnerError> {
    let id = plan.id.to_string();
    let Some(claim) = claims::try_claim(&ws.layout(), &id, claims::lease())? else {
        return Ok(Outcome::Skipped);
    };
    // Planned earlier, finished by another worker since: never computed again.
    if is_done(ws, &id) {
        return Ok(Outcome::AlreadyDone);
    }
    on_event(Progress::RunStarted {
        plan,
        index: slot.index,
        pending: slot.pending,
    });
    log_execution(ws, &id, "start", &claim);
    let outcome = run_one(ws, planned, plan, data, &claim, &mut |e| {
        on_event(Progress::of_run(plan, e))
    })?;
    drop(claim);
    if matches!(outcome, Outcome::Done { .. } | Outcome::Failed { .. }) {
        let _guard = catalog.lock();
        // Another process (a concurrent worker or task, a `query` snapshot) may hold the
        // catalog for a moment: `open_catalog` waits for it.
        let indexed = open_catalog(ws).and_then(|mut reg| Ok(reg.index_run(ws.layout().run(&id))?));
        if let Err(e) = indexed {
            // The folder is complete; the catalog was busy or failed. Said, never dropped: the
            // next `gaitcast registry index` (or `run`) indexes it.
            on_event(Progress::Warning {
                plan: Some(plan),
                message: &format!(
                    "run {id} is complete but not indexed ({e}); `gaitcast registry index` will \
                     index it"
                ),
            });
        }
    }
    Ok(outcome)
}

/// Executes exactly one planned run (a Slurm array task's job): claimed, checked for done after
/// the claim, committed and indexed as in [`execute_pending`].
pub fn execute_one(
    ws: &Workspace,
    planned: &Planned,
    run_id: &str,
    on_event: &OnProgress<'_>,
) -> Result<Outcome, RunnerError> {
    let plan = planned
        .runs
        .iter()
        .find(|p| p.id.to_string() == run_id)
        .ok_or_else(|| {
            RunnerError::Plan(format!(
                "run {run_id} is not in the plan of {}",
                planned.spec_path.display()
            ))
        })?;
    let done = is_done(ws, run_id);
    on_event(Progress::Planned {
        experiment: planned.spec.name(),
        total: 1,
        done: usize::from(done),
        pending: usize::from(!done),
    });
    if done {
        return Ok(Outcome::AlreadyDone);
    }
    clean_stale(ws);
    let (seqs, test) = load_data(planned)?;
    let data = run_data(planned, &seqs, test.as_deref());
    let clock = Instant::now();
    let catalog = Mutex::new(());
    let slot = Slot {
        index: 0,
        pending: 1,
    };
    let outcome = claim_and_run(ws, planned, plan, &data, &catalog, slot, on_event)?;
    let seconds = clock.elapsed().as_secs_f64();
    report_outcome(on_event, plan, 0, 1, &outcome, seconds);
    Ok(outcome)
}

/// Loads the sequences an experiment reads.
pub fn load_data(planned: &Planned) -> Result<(Vec<Sequence>, Option<Vec<Sequence>>), RunnerError> {
    let seqs = planned.dataset.load_all()?;
    let test = planned
        .test_dataset
        .as_ref()
        .map(|d| d.load_all())
        .transpose()?;
    Ok((seqs, test))
}

/// What every run of `planned` reads, over the loaded sequences.
fn run_data<'a>(
    planned: &'a Planned,
    seqs: &'a [Sequence],
    test: Option<&'a [Sequence]>,
) -> RunData<'a> {
    RunData {
        dataset: &planned.dataset.manifest.name,
        seqs,
        test: match (&planned.test_dataset, test) {
            (Some(d), Some(t)) => Some((d.manifest.name.as_str(), t)),
            _ => None,
        },
        eval_start: eval_start(&planned.spec),
    }
}

/// The first scored step of an experiment: its largest input window minus one (or 0 when the
/// edge rule pads the start).
pub fn eval_start(spec: &Spec) -> usize {
    match spec.window().edge {
        Edge::PadStart => 0,
        Edge::FullWindow => spec
            .models()
            .iter()
            .map(|m| m.spec.input_window())
            .max()
            .unwrap_or(1)
            .saturating_sub(1),
    }
}

/// Summary of an execution.
#[derive(Debug, Default, Clone)]
pub struct Summary {
    pub done: usize,
    pub failed: usize,
    pub skipped: usize,
    pub already_done: usize,
}

/// Executes every pending run of `planned` with `jobs` worker threads, indexing each finished
/// run into the registry (if the catalog is busy the run is indexed by the next
/// `gaitcast registry index`; its files are complete either way).
/// The order pending runs execute in: the plan's, except that self-labelling runs go round-robin
/// over their new users (each user's first run, then each user's second, …). A user's runs share
/// its day 0 and many later days, which one worker trains while another that needs it waits:
/// workers started together then train different users instead of waiting for each other.
/// Only the order changes: every run is the same computation.
pub fn execution_order(pending: Vec<&RunPlan>) -> Vec<&RunPlan> {
    let mut per_user: BTreeMap<&str, usize> = BTreeMap::new();
    let mut keyed: Vec<(usize, usize, &RunPlan)> = pending
        .into_iter()
        .enumerate()
        .map(|(i, r)| {
            let rank = match (&r.protocol, &r.fold) {
                (
                    RunProtocol::SelfLabellingDays { .. },
                    FoldSpec::LeaveOneUserOut { test_user },
                ) => {
                    let n = per_user.entry(test_user.as_str()).or_insert(0);
                    *n += 1;
                    *n - 1
                }
                _ => i,
            };
            (rank, i, r)
        })
        .collect();
    keyed.sort_by_key(|(rank, i, _)| (*rank, *i));
    keyed.into_iter().map(|(_, _, r)| r).collect()
}

pub fn execute_pending(
    ws: &Workspace,
    planned: &Planned,
    jobs: usize,
    on_event: &OnProgress<'_>,
) -> Result<Summary, RunnerError> {
    clean_stale(ws);
    std::fs::create_dir_all(&ws.registry).map_err(|e| RunnerError::io(&ws.registry, e))?;
    {
        let mut reg = open_catalog(ws)?;
        // Runs completed while the catalog was busy (a finished folder is never left
        // unindexed for long): indexed now, before planning what is pending.
        let report = reg.index_new()?;
        for skipped in &report.skipped {
            // A damaged run is moved aside by indexing and computed again below.
            on_event(Progress::Warning {
                plan: None,
                message: &format!("registry: {}: {}", skipped.dir.display(), skipped.error),
            });
        }
        record_experiment(&mut reg, planned)?;
    }
    // Done as the run folders say now: indexing may have moved a damaged run aside since the
    // plan was made, and another worker may have finished runs meanwhile.
    let done = done_runs(ws);
    let selected = planned.selected();
    let pending: Vec<&RunPlan> = execution_order(
        selected
            .iter()
            .copied()
            .filter(|r| !done.contains(&r.id.to_string()))
            .collect(),
    );
    let total = pending.len();
    let mut summary = Summary {
        already_done: selected.len() - total,
        ..Default::default()
    };
    on_event(Progress::Planned {
        experiment: planned.spec.name(),
        total: selected.len(),
        done: summary.already_done,
        pending: total,
    });
    if total == 0 {
        return Ok(summary);
    }
    let (seqs, test) = load_data(planned)?;
    let data = run_data(planned, &seqs, test.as_deref());
    let queue = Mutex::new(
        pending
            .into_iter()
            .enumerate()
            .collect::<Vec<_>>()
            .into_iter(),
    );
    let tally = Mutex::new(&mut summary);
    let catalog = Mutex::new(());
    let worker = || -> Result<(), RunnerError> {
        loop {
            let next = queue
                .lock()
                .map_err(|_| RunnerError::Plan("queue poisoned".into()))?
                .next();
            let Some((index, plan)) = next else {
                return Ok(());
            };
            let clock = Instant::now();
            let slot = Slot {
                index,
                pending: total,
            };
            let outcome = claim_and_run(ws, planned, plan, &data, &catalog, slot, on_event)?;
            if let Ok(mut t) = tally.lock() {
                match outcome {
                    Outcome::Done(_) => t.done += 1,
                    Outcome::Failed { .. } => t.failed += 1,
                    Outcome::Skipped => t.skipped += 1,
                    Outcome::AlreadyDone => t.already_done += 1,
                }
            }
            let seconds = clock.elapsed().as_secs_f64();
            report_outcome(on_event, plan, index, total, &outcome, seconds);
        }
    };
    let jobs = jobs.max(1);
    let results: Vec<Result<(), RunnerError>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..jobs).map(|_| s.spawn(worker)).collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err(RunnerError::Plan("a worker panicked".into())))
            })
            .collect()
    });
    results.into_iter().collect::<Result<Vec<()>, _>>()?;
    Ok(summary)
}

/// Records an experiment in the catalog: its spec (history appended when new), the runs it
/// plans, its current claims with the runs each reads, and the declarations committed beside
/// its spec (a fresh clone's registry learns them here).
pub(crate) fn record_experiment(
    reg: &mut gaitcast_registry::Registry,
    planned: &Planned,
) -> Result<(), RunnerError> {
    let name = planned.spec.name();
    let ids: Vec<String> = planned.runs.iter().map(|r| r.id.to_string()).collect();
    reg.add_experiment_with_runs(
        name,
        planned.spec_path.to_string_lossy().as_ref(),
        &planned.spec_yaml,
        &ids,
    )?;
    reg.sync_declarations(name, &planned.spec_path)?;
    reg.set_experiment_claims(name, &experiment_claims(planned))?;
    Ok(())
}

/// The spec's claims, each with the planned runs of the models it reads.
pub fn experiment_claims(planned: &Planned) -> Vec<gaitcast_registry::ExperimentClaim> {
    planned
        .spec
        .claims()
        .into_iter()
        .map(|claim| {
            let runs = planned
                .runs
                .iter()
                .filter(|r| claim.models.contains(&r.model))
                .map(|r| r.id.to_string())
                .collect();
            gaitcast_registry::ExperimentClaim { claim, runs }
        })
        .collect()
}

/// `gaitcast experiment declare`: plans the spec at `spec_path` (nothing runs), records the
/// experiment and appends a declaration of its claims to the committed file beside the spec
/// and to the registry's copy; returns it with how each claim now stands.
pub fn declare(
    ws: &Workspace,
    spec_path: &Path,
    note: Option<&str>,
) -> Result<
    (
        gaitcast_registry::Declaration,
        Vec<gaitcast_registry::ClaimStatus>,
    ),
    RunnerError,
> {
    let planned = plan(ws, spec_path)?;
    let claims = planned.spec.claims();
    if claims.is_empty() {
        return Err(RunnerError::Plan(format!(
            "{}: the spec makes no claim (no `compare:` and no `days-tests:`): nothing to declare",
            spec_path.display()
        )));
    }
    std::fs::create_dir_all(&ws.registry).map_err(|e| RunnerError::io(&ws.registry, e))?;
    let mut reg = open_catalog(ws)?;
    reg.index_new()?;
    record_experiment(&mut reg, &planned)?;
    let declaration = reg.declare(
        planned.spec.name(),
        &planned.spec_path,
        &planned.spec_yaml,
        &claims,
        note,
    )?;
    let status = reg.claim_status(planned.spec.name())?;
    Ok((declaration, status))
}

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
