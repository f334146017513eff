//! Successive halving of a sweep (`sweep.halving`, [`gaitcast_spec::Halving`]), run before an
//! execution's queue.
//!
//! A **bracket** is the runs of one swept network model in one outer fold and seed: its
//! variants. Rung `k` trains each surviving variant to `min_epochs · eta^k` epochs, paused
//! there with its checkpoint kept ([`gaitcast_models::Training::pause_after`]), and ranks the
//! variants by their best validation loss so far. That loss is measured on the validation users
//! drawn from the fold's training users, so no test user steers the choice. The best
//! `ceil(n / eta)` go on; the others are committed as **stopped** runs (`run.json` status
//! `stopped`, with their training log, no test metrics, and their rung trainings' summed cost
//! as their system figures). When the next rung would reach a
//! variant's last epoch, or one variant is left, the survivors go back to the queue and train to
//! their end, continuing from their checkpoints, so a survivor's run is bit for bit the run the
//! sweep without halving computes.
//!
//! Resumable like every run: a stopped run is a committed folder, a survivor's rung training
//! is its checkpoint, and a run already done (by an earlier execution) counts with the loss
//! its training log holds at each rung. Each rung training holds the run's claim; halving
//! ranks a whole bracket, so it runs in the process that executes the sweep: with the Slurm
//! executor, the submitting process trains the rungs and the survivors go to the job array,
//! each continuing from its rung checkpoint.

use super::*;
use crate::execute::{FitInput, fit, fold_users, of_users};
use gaitcast_registry::rows::{self, Row, TrainLogRow};

/// What halving did.
#[derive(Debug, Default, Clone)]
pub struct HalvingReport {
    /// Runs it stopped now, and those an earlier execution stopped.
    pub stopped: BTreeSet<String>,
    /// Rung trainings it ran.
    pub rung_trainings: usize,
}

/// The rungs below `max_epochs`: `min_epochs · eta^k`.
pub fn rungs(h: gaitcast_spec::Halving, max_epochs: usize) -> Vec<usize> {
    let mut out = Vec::new();
    let mut r = h.min_epochs.max(1);
    while r < max_epochs {
        out.push(r);
        r = r.saturating_mul(h.eta.max(2));
    }
    out
}

/// The best validation loss of the epochs up to `rung` (`None` without one).
pub fn rung_loss(log: &[TrainLogRow], rung: usize) -> Option<f64> {
    log.iter()
        .filter(|r| r.epoch >= 1 && r.epoch as usize <= rung)
        .filter_map(|r| r.val_loss)
        .filter(|v| v.is_finite())
        .min_by(f64::total_cmp)
}

/// How many of `n` go on to the next rung.
pub fn survivors(n: usize, eta: usize) -> usize {
    n.div_ceil(eta.max(2)).max(1)
}

/// The brackets of `planned`: per swept network model, outer fold and seed, its variants' runs
/// (only brackets of two or more).
fn brackets(planned: &Planned) -> Vec<Vec<&RunPlan>> {
    let mut by: BTreeMap<(String, String, u64), Vec<&RunPlan>> = BTreeMap::new();
    for plan in planned.selected() {
        if plan.sweep.is_empty() || plan.spec.training().is_none() {
            continue;
        }
        let fold = format!("{:?}", plan.fold);
        by.entry((plan.model.clone(), fold, plan.seed))
            .or_default()
            .push(plan);
    }
    by.into_values().filter(|b| b.len() >= 2).collect()
}

/// A run's state before a rung.
enum Standing {
    /// Its folder is committed: done (its training log gives the rung losses) or stopped.
    Done(Vec<TrainLogRow>),
    Stopped,
    Pending,
}

fn standing(ws: &Workspace, id: &str) -> Result<Standing, RunnerError> {
    let dir = ws.layout().run(id);
    match RunRecord::read(&dir).map(|r| r.status) {
        Ok(RunStatus::Done) => Ok(Standing::Done(read_log(&dir)?)),
        Ok(RunStatus::Stopped) => Ok(Standing::Stopped),
        _ => Ok(Standing::Pending),
    }
}

fn read_log(dir: &Path) -> Result<Vec<TrainLogRow>, RunnerError> {
    let path = dir.join(TrainLogRow::KIND.file_name());
    if !path.is_file() {
        return Ok(Vec::new());
    }
    Ok(rows::read_file::<TrainLogRow>(&path)
        .map_err(crate::results::rows_error)?
        .into_iter()
        .map(|(_, r)| r)
        .collect())
}

/// Trains `plan`'s network to `rung` epochs (paused there, its checkpoint kept; a training that
/// ends before stops there) and returns its log so far (or why the training failed) with what
/// the rung training cost. A run another worker holds is the outer error: halving cannot rank
/// without it.
fn train_to(
    ws: &Workspace,
    plan: &RunPlan,
    data: &RunData<'_>,
    rung: usize,
    on_event: &OnProgress<'_>,
) -> Result<
    (
        Result<Vec<TrainLogRow>, String>,
        gaitcast_registry::RunSystem,
    ),
    RunnerError,
> {
    let id = plan.id.to_string();
    let Some(_claim) = claims::try_claim(&ws.layout(), &id, claims::lease())? else {
        return Err(RunnerError::Plan(format!(
            "run {id} is held by another worker: successive halving ranks a whole bracket, so \
             one process executes the sweep"
        )));
    };
    let meter = crate::system::Meter::start();
    let trained = (|| {
        let (train_users, _) = fold_users(&plan.fold, data.dataset, data.seqs)?;
        rung_fit(ws, plan, data, rung, &train_users, on_event)
    })();
    Ok((trained.map_err(|e| e.to_string()), meter.read()))
}

/// Two legs' costs as one: CPU times summed, the peaks and counts the larger, the host and
/// process the later leg's.
fn add_costs(
    a: &gaitcast_registry::RunSystem,
    b: gaitcast_registry::RunSystem,
) -> gaitcast_registry::RunSystem {
    let sum = |x: Option<f64>, y: Option<f64>| match (x, y) {
        (Some(x), Some(y)) => Some(x + y),
        (x, y) => x.or(y),
    };
    gaitcast_registry::RunSystem {
        cpu_s: sum(a.cpu_s, b.cpu_s),
        thread_cpu_s: sum(a.thread_cpu_s, b.thread_cpu_s),
        peak_rss_mb: match (a.peak_rss_mb, b.peak_rss_mb) {
            (Some(x), Some(y)) => Some(x.max(y)),
            (x, y) => x.or(y),
        },
        threads: a.threads.max(b.threads),
        shared_runs: a.shared_runs.max(b.shared_runs),
        ..b
    }
}

/// The rung training itself.
fn rung_fit(
    ws: &Workspace,
    plan: &RunPlan,
    data: &RunData<'_>,
    rung: usize,
    train_users: &[String],
    on_event: &OnProgress<'_>,
) -> Result<Vec<TrainLogRow>, RunnerError> {
    let id = plan.id.to_string();
    let checkpoints = ws.layout().run_checkpoints(&id);
    let input = FitInput {
        dataset: data.dataset,
        features: &plan.dataset.features,
        target_half: plan.window.target_half,
        seed: plan.seed,
        train: of_users(data.seqs, train_users),
        validation: None,
        checkpoints: Some(&checkpoints),
        pause_after: Some(rung),
    };
    let (_, log) = fit(&plan.spec, &input, &mut |e| {
        on_event(Progress::of_run(plan, e))
    })?;
    Ok(log)
}

/// How a run leaves a bracket.
enum Left {
    /// Ranked out at a rung: `stopped`, with why.
    Stopped(String),
    /// Its rung training failed: `failed`, with the error (a run that fails is recorded so,
    /// as outside halving).
    Failed(String),
}

/// Commits `plan` as it left the bracket: `run.json` (status `stopped` with why, or `failed`
/// with the error) and its training log, atomically as every run folder. A stopped run's
/// checkpoint is kept: a plan without halving that computes the run continues from it.
fn commit_left(
    ws: &Workspace,
    planned: &Planned,
    plan: &RunPlan,
    log: &[TrainLogRow],
    left: Left,
    system: Option<gaitcast_registry::RunSystem>,
) -> Result<(), RunnerError> {
    let id = plan.id.to_string();
    let layout = ws.layout();
    let tmp = layout.run_staging(&id, std::process::id());
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).map_err(|e| RunnerError::io(&tmp, e))?;
    let results = RunResults {
        train_log: log.to_vec(),
        ..Default::default()
    };
    results.write(
        &tmp,
        &RunIdentity {
            run_id: &id,
            experiment: &plan.experiment,
            model: &plan.model,
        },
    )?;
    let now = gaitcast_registry::now_rfc3339();
    let mut rec = match left {
        Left::Stopped(note) => {
            let mut rec = record(planned, plan, RunStatus::Stopped, None, &now, 0.0);
            rec.note = Some(note);
            rec
        }
        Left::Failed(error) => record(planned, plan, RunStatus::Failed, Some(error), &now, 0.0),
    };
    rec.code_version = Some(ws.code_version.clone());
    rec.wall_s = Some(log.iter().map(|r| r.seconds).sum());
    rec.system = system;
    write_record(&tmp, &rec)?;
    fs::commit_dir(&tmp, &layout.run(&id)).map_err(layout_error)?;
    Ok(())
}

/// Runs the rungs of every bracket of `planned` (see the module docs); returns the runs that
/// are stopped, which the queue leaves out.
pub(crate) fn halve(
    ws: &Workspace,
    planned: &Planned,
    data: &RunData<'_>,
    h: gaitcast_spec::Halving,
    jobs: usize,
    on_event: &OnProgress<'_>,
) -> Result<HalvingReport, RunnerError> {
    let mut report = HalvingReport::default();
    let brackets = brackets(planned);
    // Per bracket, the variants still in it, and each one's log so far.
    let mut alive: Vec<Vec<&RunPlan>> = Vec::new();
    let mut logs: BTreeMap<String, Vec<TrainLogRow>> = BTreeMap::new();
    let mut done: BTreeSet<String> = BTreeSet::new();
    // What each run's rung trainings cost so far (a stopped run's figures).
    let mut costs: BTreeMap<String, gaitcast_registry::RunSystem> = BTreeMap::new();
    for bracket in &brackets {
        let mut left = Vec::new();
        for plan in bracket {
            let id = plan.id.to_string();
            match standing(ws, &id)? {
                Standing::Stopped => {
                    report.stopped.insert(id);
                }
                Standing::Done(log) => {
                    logs.insert(id.clone(), log);
                    done.insert(id);
                    left.push(*plan);
                }
                Standing::Pending => left.push(*plan),
            }
        }
        alive.push(left);
    }
    let max_epochs = |b: &[&RunPlan]| {
        b.iter()
            .filter_map(|p| p.spec.training().map(|t| t.epochs))
            .max()
            .unwrap_or(0)
    };
    for (k, rung) in rungs(h, usize::MAX).into_iter().enumerate() {
        // The brackets this rung ranks: more than one variant, and epochs beyond it.
        let active: Vec<usize> = (0..alive.len())
            .filter(|&b| alive[b].len() > 1 && rung < max_epochs(&alive[b]))
            .collect();
        if active.is_empty() {
            break;
        }
        let tasks: Vec<&RunPlan> = active
            .iter()
            .flat_map(|&b| alive[b].iter().copied())
            .filter(|p| !done.contains(p.id.as_str()))
            .collect();
        report.rung_trainings += tasks.len();
        let trained = train_all(ws, data, &tasks, rung, jobs, on_event)?;
        let mut failed: BTreeSet<String> = BTreeSet::new();
        for (id, (result, cost)) in trained {
            let total = match costs.get(&id) {
                Some(before) => add_costs(before, cost),
                None => cost,
            };
            costs.insert(id.clone(), total);
            match result {
                Ok(log) => {
                    logs.insert(id, log);
                }
                Err(error) => {
                    let plan = tasks
                        .iter()
                        .find(|p| p.id.as_str() == id)
                        .expect("a task of this rung");
                    commit_left(
                        ws,
                        planned,
                        plan,
                        &[],
                        Left::Failed(error),
                        costs.get(&id).cloned(),
                    )?;
                    index_quietly(ws, &id, plan, on_event);
                    failed.insert(id);
                }
            }
        }
        for &b in &active {
            alive[b].retain(|p| !failed.contains(p.id.as_str()));
            let mut ranked: Vec<(f64, &RunPlan)> = alive[b]
                .iter()
                .map(|p| {
                    let loss = logs
                        .get(p.id.as_str())
                        .and_then(|l| rung_loss(l, rung))
                        .unwrap_or(f64::INFINITY);
                    (loss, *p)
                })
                .collect();
            // Lowest loss first; ties in plan order (stable sort).
            ranked.sort_by(|a, b| a.0.total_cmp(&b.0));
            let keep = survivors(ranked.len(), h.eta);
            for (rank, (loss, plan)) in ranked.iter().enumerate().skip(keep) {
                let id = plan.id.to_string();
                if done.contains(&id) {
                    // Already trained to its end by an earlier execution: nothing to save.
                    continue;
                }
                let note = format!(
                    "stopped by successive halving at rung {} (epoch {rung}): best validation \
                     loss {loss:.5}, rank {} of {} in its fold and seed; {keep} went on",
                    k + 1,
                    rank + 1,
                    ranked.len()
                );
                on_event(Progress::of_run(plan, RunEvent::Notice(&note)));
                let log = logs.get(&id).cloned().unwrap_or_default();
                commit_left(
                    ws,
                    planned,
                    plan,
                    &log,
                    Left::Stopped(note),
                    costs.get(&id).cloned(),
                )?;
                index_quietly(ws, &id, plan, on_event);
                report.stopped.insert(id);
            }
            alive[b] = ranked.into_iter().take(keep).map(|(_, p)| p).collect();
        }
    }
    Ok(report)
}

/// What one rung training gave: its log, or why it failed.
type Trained = BTreeMap<
    String,
    (
        Result<Vec<TrainLogRow>, String>,
        gaitcast_registry::RunSystem,
    ),
>;

/// Trains each of `tasks` to `rung` with `jobs` workers; their logs (or errors) by run id. A
/// run another worker holds stops the whole halving.
fn train_all(
    ws: &Workspace,
    data: &RunData<'_>,
    tasks: &[&RunPlan],
    rung: usize,
    jobs: usize,
    on_event: &OnProgress<'_>,
) -> Result<Trained, RunnerError> {
    let queue = Mutex::new(tasks.iter().copied());
    let out = Mutex::new(BTreeMap::new());
    let worker = || -> Result<(), RunnerError> {
        loop {
            let next = queue
                .lock()
                .map_err(|_| RunnerError::Plan("queue poisoned".into()))?
                .next();
            let Some(plan) = next else { return Ok(()) };
            let result = train_to(ws, plan, data, rung, on_event)?;
            out.lock()
                .map_err(|_| RunnerError::Plan("results poisoned".into()))?
                .insert(plan.id.to_string(), result);
        }
    };
    in_workers(jobs.min(tasks.len().max(1)), worker)?;
    out.into_inner()
        .map_err(|_| RunnerError::Plan("results poisoned".into()))
}

/// Indexes a stopped run; a busy catalog leaves it to the next index, and says so.
fn index_quietly(ws: &Workspace, id: &str, plan: &RunPlan, on_event: &OnProgress<'_>) {
    let indexed = open_catalog(ws).and_then(|mut reg| Ok(reg.index_run(ws.layout().run(id))?));
    if let Err(e) = indexed {
        on_event(Progress::Warning {
            plan: Some(plan),
            message: &format!(
                "run {id} is stopped but not indexed ({e}); `gaitcast registry index` will index it"
            ),
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(epoch: i32, val: Option<f64>) -> TrainLogRow {
        TrainLogRow {
            epoch,
            train_loss: 1.0,
            val_loss: val,
            val_auroc: None,
            seconds: 1.0,
        }
    }

    #[test]
    fn rungs_survivors_and_the_loss_at_a_rung() {
        let h = gaitcast_spec::Halving {
            min_epochs: 2,
            eta: 2,
        };
        assert_eq!(rungs(h, 20), [2, 4, 8, 16]);
        assert_eq!(rungs(h, 16), [2, 4, 8]);
        assert_eq!(rungs(h, 2), Vec::<usize>::new());
        let h3 = gaitcast_spec::Halving {
            min_epochs: 1,
            eta: 3,
        };
        assert_eq!(rungs(h3, 10), [1, 3, 9]);
        assert_eq!(
            [16, 9, 8, 3, 2, 1].map(|n| survivors(n, 2)),
            [8, 5, 4, 2, 1, 1]
        );
        assert_eq!(survivors(16, 4), 4);
        // The best loss up to the rung, later epochs and a fine-tune's epoch 0 aside.
        let log = [
            row(0, Some(0.1)),
            row(1, Some(0.9)),
            row(2, Some(0.7)),
            row(3, None),
            row(4, Some(0.2)),
        ];
        assert_eq!(rung_loss(&log, 2), Some(0.7));
        assert_eq!(rung_loss(&log, 3), Some(0.7));
        assert_eq!(rung_loss(&log, 4), Some(0.2));
        assert_eq!(rung_loss(&log[..1], 4), None);
    }
}
