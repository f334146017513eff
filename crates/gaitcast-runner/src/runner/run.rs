//! One run: claimed, computed in a staging folder, committed and indexed; what happened to it.

use super::*;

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
pub(crate) fn report_outcome(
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
pub(crate) fn log_execution(ws: &Workspace, run_id: &str, event: &str, claim: &claims::Claim) {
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
pub(crate) fn is_done(ws: &Workspace, id: &str) -> bool {
    RunRecord::read(&ws.layout().run(id)).is_ok_and(|r| r.status == RunStatus::Done)
}

/// A run's fold as the `runs` row names it, and its held-out user (leave-one-user-out).
pub(crate) fn fold_of(plan: &RunPlan) -> (String, Option<String>) {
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
pub(crate) fn summarize(plan: &RunPlan, results: &RunResults, wall_s: f64) -> RunSummary {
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

pub(crate) fn record(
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
        note: None,
        system: None,
    }
}

/// Writes `rec` as the `run.json` of the run folder being staged in `dir`.
pub(crate) fn write_record(dir: &Path, rec: &RunRecord) -> Result<(), RunnerError> {
    let json = serde_json::to_string_pretty(rec).map_err(|e| RunnerError::Plan(e.to_string()))?;
    let run_json = dir.join(gaitcast_registry::RUN_JSON);
    std::fs::write(&run_json, json).map_err(|e| RunnerError::io(&run_json, e))
}

/// Executes one run and writes its folder atomically. Never panics on a failing run: the
/// error is recorded in `run.json`.
pub(crate) fn run_one(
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
    let meter = crate::system::Meter::start();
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
            fitted.save(tmp.join(RegistryLayout::RUN_MODEL_DIR))?;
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
    rec.system = Some(meter.read());
    drop(meter);
    write_record(&tmp, &rec)?;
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
pub(crate) struct Slot {
    pub(crate) index: usize,
    pub(crate) pending: usize,
}

/// Claims and executes one run, then indexes it: `Skipped` when another worker holds a live
/// claim, `AlreadyDone` when it is done by the time the claim is held. Reports
/// [`Progress::RunStarted`] once the claim is held, then the run's own events.
pub(crate) fn claim_and_run(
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
