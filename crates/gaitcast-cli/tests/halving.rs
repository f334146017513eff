//! Successive halving end to end (`sweep.halving`): a four-variant sweep over three
//! leave-one-user-out folds with and without halving. The runs halving keeps are exactly those
//! its rule picks from the full sweep's own training logs, fold by fold; they are bit for bit
//! the full sweep's runs; the others are recorded `stopped`; nothing is recomputed after, by the
//! local executor or the Slurm one.

mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use common::{csv, ok};

fn spec(halving: bool) -> String {
    let halving = if halving {
        "  halving: { min-epochs: 1, eta: 2 }\n"
    } else {
        ""
    };
    format!(
        r#"
name: halve
dataset: {{ path: data/synthetic, features: [left_thigh_angle, right_thigh_angle] }}
window: {{ target-half: 15 }}
folds: leave-one-user-out
seeds: [0]
models:
  tcn:
    arch: tcn
    channels: [8, 8, 8]
    epochs: 4
    patience: 10
    batch: 4
    crop: 128
    max-steps-per-epoch: 3
    val-users: 1
sweep:
  grid:
    tcn.lr: [0.0003, 0.001, 0.003, 0.01]
{halving}protocol: cross-validation
"#
    )
}

/// `(run_id, fold, status)` of every run.
fn runs(d: &Path) -> Vec<(String, String, String)> {
    csv("SELECT run_id, fold, status FROM runs ORDER BY 1", d)
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[0].to_owned(), f[1].to_owned(), f[2].to_owned())
        })
        .collect()
}

#[test]
fn halving_keeps_what_its_rule_picks_from_the_full_sweep_and_the_same_runs() {
    let full = tempfile::tempdir().expect("tempdir");
    let halved = tempfile::tempdir().expect("tempdir");
    common::run_spec(full.path(), "halve", &spec(false));
    common::run_spec(halved.path(), "halve", &spec(true));

    let all = runs(full.path());
    assert_eq!(all.len(), 12, "{all:?}");
    assert!(all.iter().all(|r| r.2 == "done"));
    // The full sweep's validation loss per run and epoch.
    let mut loss: BTreeMap<String, Vec<(i64, f64)>> = BTreeMap::new();
    for l in csv(
        "SELECT run_id, epoch, val_loss FROM train_log WHERE val_loss IS NOT NULL ORDER BY 1, 2",
        full.path(),
    )
    .lines()
    .skip(1)
    {
        let f: Vec<&str> = l.split(',').collect();
        loss.entry(f[0].to_owned())
            .or_default()
            .push((f[1].parse().expect("epoch"), f[2].parse().expect("loss")));
    }
    let best_to = |id: &str, rung: i64| {
        loss[id]
            .iter()
            .filter(|(e, _)| *e >= 1 && *e <= rung)
            .map(|(_, v)| *v)
            .fold(f64::INFINITY, f64::min)
    };
    // The rule by hand: per fold, the best 2 of 4 at epoch 1, then the best 1 of 2 at epoch 2
    // (a rung at 4 would be the last epoch). Ties keep plan order, which the ids do not give,
    // so the test needs distinct losses, as four learning rates give.
    let mut expected: BTreeSet<String> = BTreeSet::new();
    let folds: BTreeSet<&String> = all.iter().map(|r| &r.1).collect();
    for fold in folds {
        let mut alive: Vec<&str> = all
            .iter()
            .filter(|r| &r.1 == fold)
            .map(|r| r.0.as_str())
            .collect();
        for (rung, keep) in [(1, 2), (2, 1)] {
            alive.sort_by(|a, b| best_to(a, rung).total_cmp(&best_to(b, rung)));
            let losses: Vec<f64> = alive.iter().map(|id| best_to(id, rung)).collect();
            assert!(
                losses.windows(2).all(|w| w[0] < w[1]),
                "distinct losses: {losses:?}"
            );
            alive.truncate(keep);
        }
        expected.extend(alive.iter().map(|s| (*s).to_owned()));
    }

    let got = runs(halved.path());
    assert_eq!(got.len(), 12, "every run is recorded: {got:?}");
    let kept: BTreeSet<String> = got
        .iter()
        .filter(|r| r.2 == "done")
        .map(|r| r.0.clone())
        .collect();
    assert_eq!(kept, expected);
    assert_eq!(got.iter().filter(|r| r.2 == "stopped").count(), 9);

    // The kept runs are the full sweep's runs, bit for bit: the same metrics to the last digit.
    let metrics = |d: &Path, ids: &BTreeSet<String>| -> Vec<String> {
        csv(
            "SELECT run_id, \"user\", \"offset\", metric, class, value FROM metrics ORDER BY 1, 2, 3, 4, 5",
            d,
        )
        .lines()
        .skip(1)
        .filter(|l| ids.iter().any(|id| l.starts_with(id.as_str())))
        .map(str::to_owned)
        .collect()
    };
    let a = metrics(halved.path(), &kept);
    assert!(!a.is_empty());
    assert_eq!(a, metrics(full.path(), &kept));
    // A stopped run keeps its training log up to its rung and has no metrics.
    let stopped_rows = csv(
        "SELECT count(*) FROM metrics m JOIN runs r USING (run_id) WHERE r.status = 'stopped'",
        halved.path(),
    );
    assert_eq!(stopped_rows.lines().nth(1), Some("0"));
    let max_epoch = csv(
        "SELECT max(l.epoch) FROM train_log l JOIN runs r USING (run_id) WHERE r.status = 'stopped'",
        halved.path(),
    );
    assert_eq!(
        max_epoch.lines().nth(1),
        Some("2"),
        "stopped at rung 1 or 2"
    );

    // Nothing is recomputed: the stopped runs count as finished for this sweep.
    let again = ok(&["run", "experiments/halve.yaml"], halved.path());
    assert!(again.contains("0 runs executed"), "{again}");
    // The Slurm executor ranks the rungs in the submitting process: here every bracket is
    // decided already, so nothing trains and nothing is submitted (crates/gaitcast-cli/tests/
    // slurm.rs runs a halving sweep on a real cluster).
    let again = ok(
        &["run", "experiments/halve.yaml", "--executor", "slurm"],
        halved.path(),
    );
    assert!(again.contains("nothing to submit"), "{again}");
}
