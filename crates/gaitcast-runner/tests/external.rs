//! External validation (`test-dataset:`): every cross-validation model is scored on its fold's
//! own test users *and* on every user of the second dataset, with rows keyed by (dataset, user)
//! so that equal user ids in the two datasets never mix; an explicit split may train on all of
//! one dataset and test on the other only; a run that scores nothing fails and says why.
//!
//! Both datasets here are synthetic and share the user ids `u01`, `u02` on purpose.

use std::collections::BTreeSet;
use std::path::Path;

use gaitcast_data::synth::SynthConfig;
use gaitcast_registry::{Registry, Value};
use gaitcast_runner::execute::{RunData, execute};
use gaitcast_runner::{Workspace, execute_pending, plan};

fn write_dataset(root: &Path, folder: &str, users: usize, seed: u64) {
    gaitcast_data::synth::write(
        &root.join(folder),
        Path::new(folder)
            .file_name()
            .and_then(|n| n.to_str())
            .expect("a folder name"),
        &SynthConfig {
            users,
            seed,
            ..SynthConfig::default()
        },
    )
    .expect("writes the synthetic data");
}

fn spec(folds: &str, test_dataset: &str) -> String {
    format!(
        "\
name: external
dataset: {{ path: data/synth-a, features: [left_thigh_angle, right_thigh_angle] }}
test-dataset: {{ path: {test_dataset} }}
window: {{ target-half: 5 }}
folds: {folds}
seeds: [0]
models:
  tcn: {{ arch: tcn, channels: [4, 4, 4], epochs: 1, batch: 4, crop: 64, max-steps-per-epoch: 1, validation: none }}
  rf: {{ arch: random-forest, trees: 3 }}
"
    )
}

fn workspace() -> (tempfile::TempDir, Workspace) {
    let dir = tempfile::tempdir().expect("temp dir");
    write_dataset(dir.path(), "data/synth-a", 3, 0);
    write_dataset(dir.path(), "data/synth-b", 2, 1);
    let ws = Workspace::at(dir.path());
    (dir, ws)
}

fn run(ws: &Workspace, yaml: &str) -> gaitcast_runner::Summary {
    let spec_path = ws.root.join("experiments/external.yaml");
    std::fs::create_dir_all(spec_path.parent().expect("parent")).expect("mkdir");
    std::fs::write(&spec_path, yaml).expect("writes the spec");
    let planned = plan(ws, &spec_path).expect("plans");
    execute_pending(ws, &planned, 1, &|_| {}).expect("executes")
}

/// (run fold, dataset, user) of every macro AUROC row at offset 0.
fn scored(ws: &Workspace) -> BTreeSet<(String, String, String)> {
    let reg = Registry::open_read_only(&ws.registry).expect("opens");
    let q = reg
        .query(
            "SELECT fold, dataset, \"user\", value FROM experiment_metrics \
             WHERE metric = 'auroc' AND class = 'macro' AND \"offset\" = 0 AND model = 'tcn'",
        )
        .expect("queries");
    q.rows
        .iter()
        .map(|r| {
            assert!(
                matches!(r[3], Value::Float(v) if (0.0..=1.0).contains(&v)),
                "{r:?}"
            );
            let text = |v: &Value| match v {
                Value::Text(s) => s.clone(),
                other => panic!("text, got {other:?}"),
            };
            (text(&r[0]), text(&r[1]), text(&r[2]))
        })
        .collect()
}

fn row(fold: &str, dataset: &str, user: &str) -> (String, String, String) {
    (fold.into(), dataset.into(), user.into())
}

#[test]
fn every_fold_is_scored_on_its_own_user_and_every_external_user() {
    let (_dir, ws) = workspace();
    let summary = run(&ws, &spec("leave-one-user-out", "data/synth-b"));
    assert_eq!((summary.done, summary.failed), (6, 0));
    let got = scored(&ws);
    let mut want = BTreeSet::new();
    for fold in ["u01", "u02", "u03"] {
        let f = format!("loso-{fold}");
        want.insert(row(&f, "synth-a", fold));
        // Before: the fold's test user was looked up in the second dataset instead.
        want.insert(row(&f, "synth-b", "u01"));
        want.insert(row(&f, "synth-b", "u02"));
    }
    assert_eq!(got, want);
}

#[test]
fn an_explicit_split_trains_on_all_of_one_dataset_and_tests_on_the_other() {
    let (_dir, ws) = workspace();
    let folds = "{ explicit: { train: [u01, u02, u03], test: [] } }";
    let summary = run(&ws, &spec(folds, "data/synth-b"));
    assert_eq!((summary.done, summary.failed), (2, 0));
    let want: BTreeSet<_> = [
        row("explicit", "synth-b", "u01"),
        row("explicit", "synth-b", "u02"),
    ]
    .into();
    assert_eq!(scored(&ws), want);
}

#[test]
fn a_test_dataset_named_like_the_dataset_is_refused() {
    let (dir, ws) = workspace();
    write_dataset(dir.path(), "other/synth-a", 2, 3);
    let spec_path = ws.root.join("experiments/external.yaml");
    std::fs::create_dir_all(spec_path.parent().expect("parent")).expect("mkdir");
    std::fs::write(&spec_path, spec("leave-one-user-out", "other/synth-a")).expect("spec");
    let err = match plan(&ws, &spec_path) {
        Ok(_) => panic!("two datasets named synth-a must be refused"),
        Err(e) => e.to_string(),
    };
    assert!(err.contains("same name as dataset `synth-a`"), "{err}");
}

/// The leave-one-user-out external experiment, planned, with its loaded data.
fn planned_external() -> (
    tempfile::TempDir,
    gaitcast_runner::runner::Planned,
    Vec<gaitcast_data::Sequence>,
    Option<Vec<gaitcast_data::Sequence>>,
) {
    let (dir, ws) = workspace();
    let spec_path = ws.root.join("experiments/external.yaml");
    std::fs::create_dir_all(spec_path.parent().expect("parent")).expect("mkdir");
    std::fs::write(&spec_path, spec("leave-one-user-out", "data/synth-b")).expect("spec");
    let planned = plan(&ws, &spec_path).expect("plans");
    let (seqs, test) = gaitcast_runner::runner::load_data(&planned).expect("loads");
    (dir, planned, seqs, test)
}

#[test]
fn a_run_that_scores_no_sample_fails_and_says_why() {
    let (_dir, planned, seqs, test) = planned_external();
    // Scoring starts beyond every sequence's end: no step of any test user can be scored.
    let data = RunData {
        dataset: "synth-a",
        seqs: &seqs,
        test: test.as_deref().map(|t| ("synth-b", t)),
        eval_start: 1_000_000,
    };
    let run = planned
        .runs
        .iter()
        .find(|r| r.model == "tcn")
        .expect("a tcn run");
    let err = match execute(run, &data, &mut |_| {}) {
        Ok(_) => panic!("a run that scores nothing must fail"),
        Err(e) => e.to_string(),
    };
    assert!(err.contains("scored no sample"), "{err}");
    assert!(
        err.contains("synth-a/u01") && err.contains("synth-b/u02"),
        "{err}"
    );
}

/// A run that scores some users but leaves one without a macro AUROC at k (its labelled steps
/// hold a single class) is not done: it fails and names that user.
#[test]
fn a_partly_scored_run_fails_and_names_the_user_without_a_score() {
    let (_dir, planned, seqs, test) = planned_external();
    let mut test = test.expect("the test dataset");
    // Every labelled step of synth-b's u02 becomes level walking: one class, no macro AUROC.
    for s in test.iter_mut().filter(|s| s.user.as_str() == "u02") {
        for l in &mut s.labels {
            if matches!(l, gaitcast_data::Label::Class(_)) {
                *l = gaitcast_data::Label::Class(gaitcast_data::Class::LG);
            }
        }
    }
    let data = RunData {
        dataset: "synth-a",
        seqs: &seqs,
        test: Some(("synth-b", &test)),
        eval_start: 0,
    };
    let run = planned
        .runs
        .iter()
        .find(|r| r.model == "rf")
        .expect("an rf run");
    let err = match execute(run, &data, &mut |_| {}) {
        Ok(_) => panic!("a partly scored run must fail"),
        Err(e) => e.to_string(),
    };
    assert!(err.contains("without a macro AUROC at k"), "{err}");
    assert!(err.contains("synth-b/u02"), "{err}");
    assert!(
        !err.contains("synth-a/"),
        "the scored users are not named: {err}"
    );
}

/// The fit check reaches the registry and the run's outcome: a TCN whose learning rate cannot
/// move its weights is flagged *not learned*, a forest that learned is not.
#[test]
fn a_model_that_did_not_learn_is_flagged_in_the_registry_and_the_outcome() {
    let (_dir, ws) = workspace();
    let yaml = spec("leave-one-user-out", "data/synth-b").replace(
        "validation: none }",
        "validation: { share: 0.3 }, lr: 1.0e-12 }",
    );
    let spec_path = ws.root.join("experiments/external.yaml");
    std::fs::create_dir_all(spec_path.parent().expect("parent")).expect("mkdir");
    std::fs::write(&spec_path, &yaml).expect("spec");
    let planned = plan(&ws, &spec_path).expect("plans");
    let flagged = std::sync::Mutex::new(Vec::new());
    execute_pending(&ws, &planned, 1, &|event| {
        if let gaitcast_runner::Progress::RunFinished { plan, summary, .. } = event {
            flagged
                .lock()
                .expect("lock")
                .push((plan.model.clone(), summary.not_learned.len()));
        }
    })
    .expect("executes");
    let flagged = flagged.into_inner().expect("lock");
    assert_eq!(flagged.len(), 6);
    for (model, n) in &flagged {
        assert_eq!(*n, usize::from(model == "tcn"), "{model}");
    }
    let reg = Registry::open_read_only(&ws.registry).expect("opens");
    let q = reg
        .query(
            "SELECT model, learned, reasons, val_sequences FROM experiment_fits \
             ORDER BY model, fold",
        )
        .expect("queries");
    assert_eq!(q.rows.len(), 6);
    for r in &q.rows {
        match (&r[0], &r[1]) {
            (Value::Text(m), Value::Bool(learned)) if m == "tcn" => {
                assert!(!learned, "{r:?}");
                assert!(
                    matches!(&r[2], Value::Text(t) if t.contains("constant predictor")),
                    "{r:?}"
                );
                assert!(
                    matches!(r[3], Value::Int(n) if n > 0),
                    "validated on a share: {r:?}"
                );
            }
            (Value::Text(m), Value::Bool(learned)) if m == "rf" => assert!(learned, "{r:?}"),
            other => panic!("unexpected row {other:?}"),
        }
    }
}
