//! An experiment's pending runs: their data, their order, executed with jobs; the experiment
//! recorded with its claims; declarations.

use super::*;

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
pub(crate) fn run_data<'a>(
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
    /// Runs successive halving left behind (`sweep.halving`), now or in an earlier execution.
    pub stopped: usize,
    /// Rung trainings successive halving ran.
    pub rung_trainings: usize,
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
        // unindexed for long): indexed now, before planning what is pending. The full walk:
        // a file damaged on disk since its run was indexed is found here, where its run can
        // be computed again, at a cost (one `stat` per file) small beside the runs a sweep
        // computes.
        let report = reg.index_changed()?;
        for skipped in &report.skipped {
            // A damaged run is moved aside by indexing and computed again below.
            on_event(Progress::Warning {
                plan: None,
                message: &format!("registry: {}: {}", skipped.dir.display(), skipped.error),
            });
        }
        // What the open worked around besides (a damaged run is said just above).
        for warning in reg.take_warnings() {
            if !matches!(
                warning,
                gaitcast_registry::RegistryWarning::DamagedRun { .. }
            ) {
                on_event(Progress::Warning {
                    plan: None,
                    message: &warning.to_string(),
                });
            }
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
    // Successive halving first: its stopped runs leave the queue, its survivors continue
    // from their rung checkpoints there.
    let pending = match planned.spec.halving() {
        Some(h) => {
            let halved = super::halving::halve(ws, planned, &data, h, jobs, on_event)?;
            summary.stopped = halved.stopped.len();
            summary.rung_trainings = halved.rung_trainings;
            pending
                .into_iter()
                .filter(|p| !halved.stopped.contains(p.id.as_str()))
                .collect()
        }
        None => pending,
    };
    let total = pending.len();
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
    in_workers(jobs, worker)?;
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
