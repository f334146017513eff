//! The progress events of a real execution (a seeded synthetic dataset, a tiny TCN and a
//! four-tree forest, leave-one-user-out): `Planned` first, then per run `RunStarted`, its
//! epochs in order and `RunFinished`, whose summary holds exactly what the registry's rows of
//! the run say; with two jobs every run still finishes once; executed again, nothing runs.

use std::path::Path;
use std::sync::Mutex;

use gaitcast_data::synth::SynthConfig;
use gaitcast_registry::{Registry, Value};
use gaitcast_runner::{Progress, RunSummary, Workspace, execute_pending, plan};

/// A run's part of the event stream, owned.
#[derive(Debug, Clone, PartialEq)]
enum Seen {
    Planned {
        total: usize,
        done: usize,
        pending: usize,
    },
    Started {
        run: String,
        index: usize,
        pending: usize,
    },
    Epoch {
        run: String,
        epoch: usize,
        max_epochs: usize,
    },
    Note {
        run: String,
    },
    Finished {
        run: String,
        summary: Box<RunSummary>,
    },
    Other(String),
}

impl Seen {
    fn of(e: Progress<'_>) -> Self {
        match e {
            Progress::Planned {
                total,
                done,
                pending,
                ..
            } => Seen::Planned {
                total,
                done,
                pending,
            },
            Progress::RunStarted {
                plan,
                index,
                pending,
            } => Seen::Started {
                run: plan.id.to_string(),
                index,
                pending,
            },
            Progress::Epoch { plan, epoch } => Seen::Epoch {
                run: plan.id.to_string(),
                epoch: epoch.epoch,
                max_epochs: epoch.max_epochs,
            },
            Progress::Note { plan, .. } => Seen::Note {
                run: plan.id.to_string(),
            },
            Progress::RunFinished { plan, summary, .. } => Seen::Finished {
                run: plan.id.to_string(),
                summary: Box::new(summary.clone()),
            },
            other => Seen::Other(format!("{other:?}")),
        }
    }

    fn run(&self) -> Option<&str> {
        match self {
            Seen::Started { run, .. }
            | Seen::Epoch { run, .. }
            | Seen::Note { run }
            | Seen::Finished { run, .. } => Some(run),
            _ => None,
        }
    }
}

const EPOCHS: usize = 2;

fn spec() -> String {
    format!(
        "\
name: progress
dataset: {{ path: data/synthetic, features: [left_thigh_angle, right_thigh_angle] }}
window: {{ target-half: 5 }}
folds: leave-one-user-out
seeds: [0]
models:
  tcn: {{ arch: tcn, channels: [4, 4, 4], epochs: {EPOCHS}, min-epochs: {EPOCHS}, batch: 4, crop: 64, max-steps-per-epoch: 2, validation: {{ share: 0.3 }} }}
  rf: {{ arch: random-forest, trees: 4 }}
"
    )
}

fn workspace() -> (tempfile::TempDir, Workspace, std::path::PathBuf) {
    let dir = tempfile::tempdir().expect("temp dir");
    gaitcast_data::synth::write(
        &dir.path().join("data/synthetic"),
        "synthetic",
        &SynthConfig {
            users: 3,
            seed: 0,
            ..SynthConfig::default()
        },
    )
    .expect("writes the synthetic data");
    let spec_path = dir.path().join("experiments/progress.yaml");
    std::fs::create_dir_all(spec_path.parent().expect("parent")).expect("mkdir");
    std::fs::write(&spec_path, spec()).expect("writes the spec");
    let ws = Workspace::at(dir.path());
    (dir, ws, spec_path)
}

fn execute(ws: &Workspace, spec: &Path, jobs: usize) -> Vec<Seen> {
    let planned = plan(ws, spec).expect("plans");
    let seen = Mutex::new(Vec::new());
    execute_pending(ws, &planned, jobs, &|e| {
        seen.lock().expect("lock").push(Seen::of(e));
    })
    .expect("executes");
    seen.into_inner().expect("lock")
}

/// One run's events in the order they came.
fn of_run<'a>(seen: &'a [Seen], run: &str) -> Vec<&'a Seen> {
    seen.iter().filter(|s| s.run() == Some(run)).collect()
}

/// The registry's account of every run: (run_id, model, arch, fold, user, seed, wall_s,
/// epochs_run, val_loss, learned, mean macro AUROC at offset 0).
fn registry_rows(ws: &Workspace) -> Vec<Vec<Value>> {
    let reg = Registry::open_read_only(&ws.registry).expect("opens");
    reg.query(
        "SELECT r.run_id, r.model, r.arch, r.fold, r.\"user\", r.seed, r.wall_s, f.epochs_run, \
         f.val_loss, f.learned, (SELECT avg(m.value) FROM metrics AS m WHERE m.run_id = r.run_id \
         AND m.metric = 'auroc' AND m.class = 'macro' AND m.\"offset\" = 0) AS auroc \
         FROM runs AS r JOIN fits AS f USING (run_id) ORDER BY r.run_id",
    )
    .expect("queries")
    .rows
}

fn text(v: &Value) -> Option<String> {
    match v {
        Value::Text(t) => Some(t.clone()),
        Value::Null => None,
        other => panic!("not text: {other:?}"),
    }
}

fn float(v: &Value) -> Option<f64> {
    match v {
        Value::Float(f) => Some(*f),
        Value::Int(i) => Some(*i as f64),
        Value::Null => None,
        other => panic!("not a number: {other:?}"),
    }
}

#[test]
fn a_run_reports_planned_started_epochs_finished_with_the_registry_s_values() {
    let (_dir, ws, spec) = workspace();
    let seen = execute(&ws, &spec, 1);
    let runs = 6;
    assert_eq!(
        seen.first(),
        Some(&Seen::Planned {
            total: runs,
            done: 0,
            pending: runs
        }),
        "{seen:#?}"
    );
    assert!(
        !seen.iter().any(|s| matches!(s, Seen::Other(_))),
        "no failure, skip or warning: {seen:#?}"
    );
    let rows = registry_rows(&ws);
    assert_eq!(rows.len(), runs, "one run row with one fit each");
    let mut started = Vec::new();
    for row in &rows {
        let id = text(&row[0]).expect("run id");
        let events = of_run(&seen, &id);
        // Started first, finished last, the epochs in between counting up from 1.
        let Some(Seen::Started { index, pending, .. }) = events.first() else {
            panic!("{id} does not start with RunStarted: {events:#?}")
        };
        assert_eq!(*pending, runs);
        started.push(*index);
        let Some(Seen::Finished { summary, .. }) = events.last() else {
            panic!("{id} does not end with RunFinished: {events:#?}")
        };
        let epochs: Vec<(usize, usize)> = events
            .iter()
            .filter_map(|e| match e {
                Seen::Epoch {
                    epoch, max_epochs, ..
                } => Some((*epoch, *max_epochs)),
                _ => None,
            })
            .collect();
        assert_eq!(events.len(), epochs.len() + 2, "{events:#?}");
        let counted: Vec<(usize, usize)> = (1..=epochs.len()).map(|e| (e, EPOCHS)).collect();
        assert_eq!(epochs, counted, "{id}");

        // The summary is the registry's row.
        assert_eq!(summary.run_id, id);
        assert_eq!(summary.experiment, "progress");
        assert_eq!(Some(summary.model.clone()), text(&row[1]));
        assert_eq!(Some(summary.arch.clone()), text(&row[2]));
        assert_eq!(Some(summary.fold.clone()), text(&row[3]));
        assert_eq!(summary.user, text(&row[4]));
        assert_eq!(Some(summary.seed as f64), float(&row[5]));
        assert_eq!(Some(summary.wall_s), float(&row[6]), "{id}: wall time");
        let auroc = float(&row[10]).expect("an AUROC at 0");
        let mine = summary.auroc.expect("the summary's AUROC");
        assert!((mine - auroc).abs() < 1e-12, "{id}: {mine} vs {auroc}");
        assert_eq!(summary.auroc_offset, 0);
        let learned = matches!(row[9], Value::Bool(true));
        match summary.model.as_str() {
            "tcn" => {
                assert_eq!(
                    summary.epochs,
                    Some(epochs.len()),
                    "{id}: one epoch event each"
                );
                assert_eq!(float(&row[7]), Some(epochs.len() as f64));
                assert_eq!(summary.best_val_loss, float(&row[8]), "{id}");
                assert!(summary.best_val_loss.is_some(), "validated on a share");
                assert_eq!(summary.learned, Some(learned), "{id}");
                assert_eq!(summary.not_learned.is_empty(), learned, "{id}");
            }
            "rf" => {
                assert!(epochs.is_empty(), "a forest has no epochs");
                assert_eq!(summary.epochs, None);
                assert_eq!(summary.best_val_loss, None);
                assert_eq!(summary.learned, None, "a forest has no fit check");
                assert!(learned, "the registry does not flag a forest");
            }
            other => panic!("unexpected model {other}"),
        }
        let line = summary.to_string();
        assert!(line.starts_with(&id[..8]), "{line}");
        assert!(line.contains(&summary.model), "{line}");
    }
    started.sort_unstable();
    assert_eq!(started, (0..runs).collect::<Vec<_>>(), "each index once");
    // With one job the runs do not interleave: each run's events are contiguous.
    let order: Vec<&str> = seen.iter().filter_map(Seen::run).collect();
    let mut runs_in_order: Vec<&str> = order.clone();
    runs_in_order.dedup();
    assert_eq!(runs_in_order.len(), runs, "{order:?}");

    // Planned again: everything is done, nothing starts.
    let again = execute(&ws, &spec, 1);
    assert_eq!(
        again,
        vec![Seen::Planned {
            total: runs,
            done: runs,
            pending: 0
        }]
    );
}

#[test]
fn with_two_jobs_every_run_starts_and_finishes_exactly_once() {
    let (_dir, ws, spec) = workspace();
    let seen = execute(&ws, &spec, 2);
    let rows = registry_rows(&ws);
    assert_eq!(rows.len(), 6);
    for row in &rows {
        let id = text(&row[0]).expect("run id");
        let events = of_run(&seen, &id);
        let starts = events
            .iter()
            .filter(|e| matches!(e, Seen::Started { .. }))
            .count();
        let finishes = events
            .iter()
            .filter(|e| matches!(e, Seen::Finished { .. }))
            .count();
        assert_eq!((starts, finishes), (1, 1), "{id}: {events:#?}");
        assert!(matches!(events.first(), Some(Seen::Started { .. })));
        assert!(matches!(events.last(), Some(Seen::Finished { .. })));
    }
}
