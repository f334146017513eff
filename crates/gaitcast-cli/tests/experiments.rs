//! Experiments end to end on synthetic data: run → registry → SQL, resume, kill and resume,
//! failures, malformed specs, rebuild. Real processes, a real DuckDB file, real Parquet files.

mod common;

use common::{bin, gaitcast};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn out(o: &Output) -> String {
    common::output(o)
}

/// The tiny experiment: a TCN and a forest, leave-one-user-out on three synthetic users.
fn tiny() -> String {
    common::tiny_spec(
        "tiny",
        Some("a seconds-long experiment for the tests"),
        3,
        true,
    )
}

/// A workspace with 3 synthetic users and the tiny experiment.
fn workspace() -> tempfile::TempDir {
    let dir = tempfile::tempdir().expect("temp dir");
    common::synth(dir.path(), 3, 1);
    std::fs::create_dir_all(dir.path().join("experiments")).expect("mkdir");
    std::fs::write(dir.path().join("experiments/tiny.yaml"), tiny()).expect("write spec");
    dir
}

fn query(dir: &Path, sql: &str) -> String {
    let o = gaitcast(&["query", sql, "--format", "csv"], dir);
    assert!(o.status.success(), "{}", out(&o));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn complete_runs(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir.join("registry/runs"))
        .map(|r| {
            r.flatten()
                .map(|e| e.file_name().to_string_lossy().to_string())
                .filter(|n| !n.starts_with('.'))
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

const PER_MODEL: &str = "SELECT model, count(DISTINCT \"user\") AS users, min(value) > 0.0 AND max(value) <= 1.0 AS in_range \
                         FROM experiment_metrics WHERE experiment = 'tiny' AND metric = 'auroc' AND class = 'macro' \
                         AND \"offset\" = 0 GROUP BY model ORDER BY model";

#[test]
fn run_fills_the_registry_and_a_second_run_executes_nothing() {
    let dir = workspace();
    let o = gaitcast(&["check", "experiments/tiny.yaml"], dir.path());
    assert!(o.status.success(), "{}", out(&o));
    assert!(out(&o).contains("6 runs (0 done, 6 to run)"), "{}", out(&o));

    let o = gaitcast(&["run", "experiments/tiny.yaml"], dir.path());
    let text = out(&o);
    assert!(o.status.success(), "{text}");
    assert!(text.contains("6 runs executed (6 done, 0 failed"), "{text}");
    assert!(text.contains("[6/6]"), "progress lines: {text}");
    assert_eq!(complete_runs(dir.path()).len(), 6);

    assert_eq!(
        query(dir.path(), PER_MODEL),
        "model,users,in_range\nrf,3,true\ntcn,3,true\n"
    );
    // The TCN estimates the whole target window; the forest only offset 0, plus its repeats.
    let offsets = query(
        dir.path(),
        "SELECT model, metric, count(DISTINCT \"offset\") AS n FROM experiment_metrics WHERE class = 'macro' \
         AND metric IN ('auroc', 'auroc_repeat') GROUP BY model, metric ORDER BY model, metric",
    );
    assert_eq!(
        offsets,
        "model,metric,n\nrf,auroc,1\nrf,auroc_repeat,16\ntcn,auroc,31\ntcn,auroc_repeat,16\n"
    );
    // Confusion matrices: 9 cells per user and model at offset 0, counts equal to the scored steps.
    let cm = query(
        dir.path(),
        "SELECT count(*) AS cells FROM confusion WHERE \"offset\" = 0",
    );
    assert_eq!(cm, "cells\n54\n");
    let models = query(dir.path(), "SELECT count(*) AS n FROM models");
    assert_eq!(models, "n\n6\n");

    let o = gaitcast(&["run", "experiments/tiny.yaml"], dir.path());
    let text = out(&o);
    assert!(o.status.success(), "{text}");
    assert!(
        text.contains("0 runs executed") && text.contains("6 already done"),
        "{text}"
    );
    assert!(
        out(&gaitcast(&["check", "experiments/tiny.yaml"], dir.path()))
            .contains("6 runs (6 done, 0 to run)")
    );

    // The catalog rebuilt from the files alone answers the same.
    let before = query(dir.path(), PER_MODEL);
    std::fs::remove_file(dir.path().join("registry/gaitcast.duckdb")).expect("remove catalog");
    let o = gaitcast(&["registry", "rebuild"], dir.path());
    assert!(
        o.status.success() && out(&o).contains("6 runs"),
        "{}",
        out(&o)
    );
    assert_eq!(query(dir.path(), PER_MODEL), before);

    // The report is rendered from the registry alone, and its table equals the registry's.
    let o = gaitcast(&["report", "tiny"], dir.path());
    assert!(o.status.success(), "{}", out(&o));
    let html = std::fs::read_to_string(dir.path().join("reports/tiny/index.html")).expect("report");
    for plot in ["auroc-offset", "timeline", "train-curves"] {
        assert!(
            html.contains(&format!("data-plot=\"{plot}\"")),
            "plot {plot} missing"
        );
    }
    assert!(html.contains("data-kind=\"repeat\""), "repeat baselines");
    assert!(
        !html.contains("http://") && !html.contains("https://"),
        "self-contained"
    );
    let per_user = query(
        dir.path(),
        "SELECT \"user\", model, printf('%.3f', avg(value)) AS v FROM experiment_metrics WHERE experiment = 'tiny' \
         AND metric = 'auroc' AND class = 'macro' AND \"offset\" = 0 GROUP BY ALL ORDER BY ALL",
    );
    for line in per_user.lines().skip(1) {
        let cells: Vec<&str> = line.split(',').collect();
        let cell = format!("data-user=\"{}\" data-model=\"{}\"", cells[0], cells[1]);
        let at = html.find(&cell).unwrap_or_else(|| panic!("no cell {cell}"));
        let shown = html[at..]
            .split('>')
            .nth(1)
            .and_then(|t| t.split('<').next())
            .unwrap_or_default();
        assert_eq!(shown, cells[2], "{cell}");
    }

    // A wrong query gets DuckDB's message and changes nothing.
    let o = gaitcast(&["query", "SELECT nonsense FROM runs"], dir.path());
    assert!(!o.status.success());
    assert!(out(&o).contains("nonsense"), "{}", out(&o));
    let o = gaitcast(&["query", "DELETE FROM runs"], dir.path());
    assert!(!o.status.success());
    assert_eq!(
        query(dir.path(), "SELECT count(*) AS n FROM runs"),
        "n\n6\n"
    );
}

#[test]
fn a_killed_run_resumes_with_nothing_lost_or_duplicated() {
    let dir = workspace();
    let mut child = Command::new(bin())
        .args(["run", "experiments/tiny.yaml"])
        .current_dir(dir.path())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start");
    // Kill it once the first run is complete and before the last.
    let deadline = Instant::now() + Duration::from_secs(600);
    while complete_runs(dir.path()).is_empty() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
    }
    child.kill().expect("kill");
    let _ = child.wait();
    let partial = complete_runs(dir.path());
    assert!(
        !partial.is_empty() && partial.len() < 6,
        "killed after {} runs",
        partial.len()
    );
    // Every visible run is complete: it has its description.
    for id in &partial {
        assert!(
            dir.path()
                .join("registry/runs")
                .join(id)
                .join("run.json")
                .is_file(),
            "{id}"
        );
    }
    let o = gaitcast(&["run", "experiments/tiny.yaml"], dir.path());
    let text = out(&o);
    assert!(o.status.success(), "{text}");
    assert!(
        text.contains(&format!("{} already done", partial.len())),
        "{text}"
    );
    let all = complete_runs(dir.path());
    assert_eq!(all.len(), 6);
    for id in &partial {
        assert!(all.contains(id), "{id} kept");
    }
    // No temporary folder survives, and each run is indexed once.
    let leftovers: Vec<String> = std::fs::read_dir(dir.path().join("registry/runs"))
        .expect("runs")
        .flatten()
        .map(|e| e.file_name().to_string_lossy().to_string())
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
    let o = gaitcast(&["registry", "index"], dir.path());
    assert!(o.status.success(), "{}", out(&o));
    assert_eq!(
        query(
            dir.path(),
            "SELECT count(*) AS n, count(DISTINCT run_id) AS d FROM runs"
        ),
        "n,d\n6,6\n"
    );
}

/// One TCN on three users, long enough to be killed in the middle of a training: 10 epochs,
/// no early stopping, a validation user.
fn long_training() -> String {
    common::tiny_spec("long", None, 4, false)
        .replace("epochs: 1", "epochs: 10\n    patience: 10")
        .replace("val-users: 0", "val-users: 1")
}

#[test]
fn a_run_killed_in_the_middle_of_a_training_continues_from_its_checkpoint() {
    let dir = workspace();
    std::fs::write(dir.path().join("experiments/long.yaml"), long_training()).expect("spec");
    let mut child = Command::new(bin())
        .args(["run", "experiments/long.yaml", "--progress", "never"])
        .current_dir(dir.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("start");
    // Killed (SIGKILL: nothing runs after it) once the first run's training is past its third
    // epoch: its checkpoint is written before the epoch's line.
    let stdout = child.stdout.take().expect("stdout");
    let mut seen = String::new();
    for line in std::io::BufRead::lines(std::io::BufReader::new(stdout)) {
        let line = line.expect("a line");
        seen.push_str(&line);
        seen.push('\n');
        if line.contains("epoch 3/10") {
            break;
        }
    }
    child.kill().expect("kill");
    let _ = child.wait();
    assert!(seen.contains("epoch 3/10"), "{seen}");
    assert!(
        complete_runs(dir.path()).is_empty(),
        "killed inside the first run"
    );
    let checkpoints: Vec<PathBuf> = std::fs::read_dir(dir.path().join("registry/checkpoints"))
        .expect("a checkpoint folder")
        .flatten()
        .map(|e| e.path())
        .collect();
    assert_eq!(checkpoints.len(), 1, "the first run's: {checkpoints:?}");
    let o = gaitcast(&["check", "experiments/long.yaml"], dir.path());
    assert!(
        out(&o).contains("1 of the runs to run continue from their trainings' checkpoints"),
        "{}",
        out(&o)
    );

    let o = gaitcast(
        &["run", "experiments/long.yaml", "--progress", "never"],
        dir.path(),
    );
    let text = out(&o);
    assert!(o.status.success(), "{text}");
    let resumed = text
        .lines()
        .find_map(|l| l.split("continuing its training after epoch ").nth(1))
        .unwrap_or_else(|| panic!("no continuation in {text}"));
    let after: usize = resumed
        .split(' ')
        .next()
        .and_then(|n| n.parse().ok())
        .expect("an epoch");
    assert!((3..10).contains(&after), "{resumed}");
    let first: Vec<&str> = text
        .lines()
        .filter(|l| l.contains("tcn user u01: epoch"))
        .collect();
    assert_eq!(
        first
            .first()
            .map(|l| l.contains(&format!("epoch {}/10", after + 1))),
        Some(true),
        "the first run continues after epoch {after}: {text}"
    );
    assert_eq!(first.len(), 10 - after, "{text}");
    assert_eq!(complete_runs(dir.path()).len(), 3);
    assert!(
        std::fs::read_dir(dir.path().join("registry/checkpoints"))
            .map(|d| d.count())
            .unwrap_or(0)
            == 0,
        "a finished run's checkpoints are removed"
    );

    // The same experiment never interrupted: the same logs and metrics, to the last bit.
    let clean = workspace();
    std::fs::write(clean.path().join("experiments/long.yaml"), long_training()).expect("spec");
    let o = gaitcast(&["run", "experiments/long.yaml"], clean.path());
    assert!(o.status.success(), "{}", out(&o));
    for sql in [
        "SELECT run_id, epoch, train_loss, val_loss, val_auroc FROM train_log ORDER BY 1, 2",
        "SELECT run_id, \"user\", metric, class, \"offset\", value FROM run_metrics \
         ORDER BY 1, 2, 3, 4, 5",
    ] {
        let (a, b) = (query(dir.path(), sql), query(clean.path(), sql));
        assert!(a.lines().count() > 3, "{a}");
        assert_eq!(a, b, "{sql}");
    }
}

#[test]
fn malformed_specs_fail_before_any_run_with_file_line_and_field() {
    let dir = workspace();
    let bad = tiny().replace("epochs: 1", "epochs: 1\n    kernel: 0");
    std::fs::write(dir.path().join("experiments/bad.yaml"), bad).expect("write");
    let o = gaitcast(&["run", "experiments/bad.yaml"], dir.path());
    assert!(!o.status.success());
    let text = out(&o);
    assert!(
        text.contains("experiments/bad.yaml:13:") && text.contains("models.tcn.kernel"),
        "{text}"
    );
    assert!(!dir.path().join("registry/runs").exists(), "nothing ran");

    let unknown = tiny().replace("trees: 4", "trees: 4\n    colour: blue");
    std::fs::write(dir.path().join("experiments/unknown.yaml"), unknown).expect("write");
    let text = out(&gaitcast(
        &["check", "experiments/unknown.yaml"],
        dir.path(),
    ));
    assert!(
        text.contains("models.rf.colour") && text.contains("unknown.yaml:"),
        "{text}"
    );

    let missing = tiny().replace("right_thigh_angle]", "right_thigh_angle, heart_rate]");
    std::fs::write(dir.path().join("experiments/missing.yaml"), missing).expect("write");
    let text = out(&gaitcast(
        &["check", "experiments/missing.yaml"],
        dir.path(),
    ));
    assert!(text.contains("heart_rate"), "{text}");
}

#[test]
fn a_failing_run_is_recorded_and_the_others_go_on() {
    let dir = workspace();
    // A learning rate that makes the loss diverge passes validation and fails each run at
    // training time; the error is recorded and the next run still executes.
    let spec = r#"
name: days
dataset: { path: data/synthetic, features: [left_thigh_angle, right_thigh_angle] }
window: { target-half: 15 }
seeds: [0]
models:
  tcn: { arch: tcn, channels: [8, 8, 8], epochs: 2, batch: 4, crop: 128, max-steps-per-epoch: 3, val-users: 0, lr: 1.0e30 }
protocol:
  self-labelling-days:
    days: 2
    sequences-per-day: 2
    orderings: 1
    new-users: [u01]
    arms: [ground-truth, self-label]
    delta: -5
    update: fine-tune
    fine-tune-epochs: 1
"#;
    std::fs::write(dir.path().join("experiments/days.yaml"), spec).expect("write");
    let o = gaitcast(&["run", "experiments/days.yaml"], dir.path());
    let text = out(&o);
    assert!(!o.status.success(), "{text}");
    assert!(
        text.contains("FAILED") && text.contains("the loss became"),
        "{text}"
    );
    let failed = query(
        dir.path(),
        "SELECT status, count(*) AS n FROM runs GROUP BY status",
    );
    assert_eq!(failed, "status,n\nfailed,2\n");

    // With a sane learning rate the same protocol runs, both arms, day by day, each day
    // fine-tuning the day before's model.
    std::fs::write(
        dir.path().join("experiments/days.yaml"),
        spec.replace(", lr: 1.0e30", ""),
    )
    .expect("write");
    let o = gaitcast(&["run", "experiments/days.yaml"], dir.path());
    assert!(o.status.success(), "{}", out(&o));
    let days = query(
        dir.path(),
        "SELECT arm, \"day\", added_sequences FROM experiment_days ORDER BY arm, \"day\"",
    );
    assert_eq!(
        days,
        "arm,day,added_sequences\nground-truth,0,0\nground-truth,1,2\nself-label,0,0\nself-label,1,2\n"
    );
    let quality = query(
        dir.path(),
        "SELECT count(*) AS n FROM days WHERE arm = 'self-label' AND \"day\" = 1 AND pseudo_label_accuracy BETWEEN 0 AND 1",
    );
    assert_eq!(quality, "n\n1\n");
    let _ = PathBuf::new();
}

/// A self-labelling spec on the synthetic users that takes δ from experiment `from`.
fn days_spec(from: &str) -> String {
    format!(
        "\
name: days
dataset: {{ path: data/synthetic, features: [left_thigh_angle, right_thigh_angle] }}
window: {{ target-half: 15 }}
seeds: [0]
models:
  tcn: {{ arch: tcn, channels: [8, 8, 8], epochs: 1, batch: 4, crop: 128, max-steps-per-epoch: 2, val-users: 1 }}
protocol:
  self-labelling-days:
    days: 1
    sequences-per-day: 2
    orderings: 1
    new-users: [u01]
    arms: [self-label]
    delta: {{ from-experiment: {from} }}
"
    )
}

/// `gaitcast check`'s estimate line for the one TCN training, and its seconds per training.
fn tcn_estimate(checked: &str) -> (String, f64) {
    let line = checked
        .lines()
        .find(|l| l.trim_start().starts_with("tcn ") && l.contains("trainings ×"))
        .unwrap_or_else(|| panic!("an estimate line for tcn: {checked}"));
    let seconds = line
        .split("1 trainings × ")
        .nth(1)
        .and_then(|rest| rest.split(" s ").next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("seconds in {line}"));
    (line.to_owned(), seconds)
}

#[test]
fn delta_from_an_experiment_counts_the_runs_it_shares() {
    let dir = workspace();
    let d = dir.path();
    common::ok(&["run", "experiments/tiny.yaml"], d);
    // The same computation under another name: it shares every run of `tiny` and computes
    // none, so no metric row names it as the experiment that computed the run.
    let again = tiny().replace("name: tiny\n", "name: tiny-again\n");
    std::fs::write(d.join("experiments/tiny-again.yaml"), again).expect("write spec");
    common::ok(&["run", "experiments/tiny-again.yaml"], d);
    assert_eq!(
        query(
            d,
            "SELECT count(*) FILTER (experiment = 'tiny-again') FROM run_metrics"
        )
        .lines()
        .nth(1),
        Some("0")
    );
    assert_eq!(
        query(
            d,
            "SELECT count(*) FROM experiment_runs WHERE experiment = 'tiny-again'"
        )
        .lines()
        .nth(1),
        Some("6")
    );
    // δ goes through experiment_runs: the shared runs count for tiny-again.
    std::fs::write(d.join("experiments/days.yaml"), days_spec("tiny-again")).expect("write");
    let checked = common::ok(&["check", "experiments/days.yaml"], d);
    assert!(checked.contains("experiments/days.yaml: "), "{checked}");
    // One run of one day: one training. Its estimate comes from tiny's three TCN runs (another
    // TCN recipe: the same architecture), per epoch, times the one epoch this recipe allows:
    // the median of their one-epoch trainings' seconds, an upper bound.
    assert!(
        checked.contains("trainings: 1 planned, 1 with day 0 shared, 1 distinct"),
        "{checked}"
    );
    let (line, printed) = tcn_estimate(&checked);
    assert!(
        line.contains("1 trainings × ")
            && line
                .contains("(median of 3 trainings in 3 runs, same architecture, another recipe: ")
            && line.contains(" s an epoch × the 1 epochs this one allows)")
            && line.ends_with(" at most (early stopping may end sooner)"),
        "{line}"
    );
    let median: f64 = query(
        d,
        "SELECT median(s) FROM (SELECT run_id, sum(seconds) AS s FROM run_train_log \
         WHERE arch = 'tcn' GROUP BY run_id)",
    )
    .lines()
    .nth(1)
    .and_then(|v| v.parse().ok())
    .expect("a median");
    assert!((printed - median).abs() <= 0.051, "{printed} vs {median}");
    assert!(checked.contains("  total "), "{checked}");
    // A recipe allowing three epochs costs three of the measured epochs, not one training of
    // the other recipe.
    std::fs::write(
        d.join("experiments/days.yaml"),
        days_spec("tiny-again").replace("epochs: 1,", "epochs: 3,"),
    )
    .expect("write");
    let checked = common::ok(&["check", "experiments/days.yaml"], d);
    let (line, printed) = tcn_estimate(&checked);
    assert!(line.contains("× the 3 epochs this one allows"), "{line}");
    assert!(
        (printed - 3.0 * median).abs() <= 0.151,
        "{printed} vs 3 × {median}"
    );
    // An experiment with no results gives no δ, and the error names it.
    std::fs::write(d.join("experiments/days.yaml"), days_spec("never-run")).expect("write");
    let error = common::fails(&["check", "experiments/days.yaml"], d);
    assert!(
        error.contains("never-run") && error.contains("no macro AUROC"),
        "{error}"
    );
}

#[test]
fn run_models_executes_a_part_of_an_experiment_and_delta_waits_for_its_whole_curve() {
    let dir = workspace();
    let d = dir.path();
    // A name the spec lacks is refused before anything runs, naming the spec's models.
    let error = common::fails(&["run", "experiments/tiny.yaml", "--models", "tcn,nope"], d);
    assert!(
        error.contains("\"nope\"") && error.contains("its models are rf, tcn"),
        "{error}"
    );
    assert!(complete_runs(d).is_empty());
    // Only the forest runs; the experiment still records all six of its runs.
    let printed = common::ok(&["run", "experiments/tiny.yaml", "--models", "rf"], d);
    assert!(
        printed.contains("6 runs (0 done, 3 to run, 3 left for later")
            && printed.contains("not in --models"),
        "{printed}"
    );
    assert_eq!(
        query(d, "SELECT arch, count(*) AS n FROM runs GROUP BY arch"),
        "arch,n\nrandom-forest,3\n"
    );
    assert_eq!(
        query(
            d,
            "SELECT count(*) AS n FROM experiment_runs WHERE experiment = 'tiny'"
        ),
        "n\n6\n"
    );
    // δ comes from the TCN, which has not run: no δ.
    std::fs::write(d.join("experiments/days.yaml"), days_spec("tiny")).expect("write");
    let error = common::fails(&["check", "experiments/days.yaml"], d);
    assert!(error.contains("no macro AUROC"), "{error}");
    // One of the TCN's three folds, computed by an experiment that shares it: a part of the
    // curve, which δ is not chosen on.
    let one = tiny().replace("name: tiny\n", "name: tiny-one\n").replace(
        "folds: leave-one-user-out\n",
        "folds: { leave-one-user-out-subset: { test-users: [u01] } }\n",
    );
    std::fs::write(d.join("experiments/tiny-one.yaml"), one).expect("write spec");
    common::ok(&["run", "experiments/tiny-one.yaml", "--models", "tcn"], d);
    assert_eq!(
        query(
            d,
            "SELECT arch, count(*) AS n FROM runs GROUP BY arch ORDER BY arch"
        ),
        "arch,n\nrandom-forest,3\ntcn,1\n"
    );
    let error = common::fails(&["check", "experiments/days.yaml"], d);
    assert!(
        error.contains("\"tcn\" has 1 of its 3 runs done")
            && error.contains("gaitcast run experiments/tiny.yaml --models tcn"),
        "{error}"
    );
    // The rest of the experiment runs what is left (the shared fold is not computed again),
    // and δ is chosen.
    let printed = common::ok(&["run", "experiments/tiny.yaml"], d);
    assert!(printed.contains("6 runs (4 done, 2 to run)"), "{printed}");
    let checked = common::ok(&["check", "experiments/days.yaml"], d);
    assert!(checked.contains("experiments/days.yaml: "), "{checked}");
}
