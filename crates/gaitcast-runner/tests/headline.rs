//! The headline (`gaitcast_analysis::headline`, what `gaitcast quickstart` prints) on a tiny real
//! registry: six real HuGaDB recordings of three participants imported, a two-fold
//! `leave-one-user-out-subset` experiment of a tiny TCN and forest run, the TCNs replayed
//! through the suit pipeline; every headline number is checked against the registry's own SQL
//! (or, for δ, `Registry::delta`), so that the printed block says what the registry holds.
//! The budgets are far too small to learn anything: this checks the plumbing, not the paper.

mod support;

use std::path::Path;

use gaitcast_analysis::headline;
use gaitcast_registry::{ModelRef, Registry, Value};
use gaitcast_runner::{Workspace, execute_pending, plan, suit_eval};
use gaitcast_suit::PipelineConfig;

const SPEC: &str = "\
name: tiny-real
dataset: { path: data/hugadb-v1, features: [left_thigh_angle, right_thigh_angle] }
window: { target-half: 60 }
folds: { leave-one-user-out-subset: { test-users: [p01, p02] } }
seeds: [0]
models:
  tcn: { arch: tcn, channels: [4, 4, 4], epochs: 1, batch: 4, crop: 128, max-steps-per-epoch: 2, validation: none }
  rf: { arch: random-forest, trees: 3 }
compare:
  - { model: tcn, against: rf, alternative: greater }
";

fn float(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("a number, got {v:?}"))
}

#[test]
fn the_headline_says_what_the_registry_holds() {
    let dir = tempfile::tempdir().expect("temp dir");
    let ws = Workspace::at(dir.path());
    support::import(dir.path(), &support::FILES);
    let spec = dir.path().join("experiments/tiny-real.yaml");
    std::fs::create_dir_all(spec.parent().expect("parent")).expect("mkdir");
    std::fs::write(&spec, SPEC).expect("writes the spec");
    let planned = plan(&ws, &spec).expect("plans");
    let summary = execute_pending(&ws, &planned, 2, &|_| {}).expect("executes");
    assert_eq!((summary.done, summary.failed), (4, 0));
    let models = Registry::open(&ws.registry)
        .expect("opens")
        .models_matching(&"tiny-real:tcn".parse::<ModelRef>().expect("a reference"))
        .expect("the TCNs");
    assert_eq!(models.len(), 2);
    suit_eval::evaluate(
        &ws,
        &models,
        Path::new("data/hugadb-v1"),
        &PipelineConfig::default(),
        |_| {},
    )
    .expect("suit replay");

    let reg = gaitcast_analysis::report::open(&ws.registry).expect("opens for reading");
    let h = headline::gather(&ws.root, &reg, "tiny-real").expect("headline");
    // Only the listed users were held out (p03 only trains).
    assert_eq!(h.users, ["p01", "p02"]);
    // The quickstart's example query answers from the same rows: one line per model, two users.
    let summary = reg
        .query(headline::MODELS_AT_K_SQL)
        .expect("the summary query runs");
    assert_eq!(summary.rows.len(), h.models.len(), "{summary:?}");
    for row in &summary.rows {
        assert_eq!(row[2].as_i64(), Some(2), "{row:?}");
    }
    assert_eq!(h.seeds, [0]);

    // Per model and user: the registry's own macro AUROC at offset 0.
    let q = reg
        .query(
            "SELECT model, \"user\", value FROM experiment_metrics WHERE experiment = 'tiny-real' \
             AND metric = 'auroc' AND class = 'macro' AND \"offset\" = 0 ORDER BY 1, 2",
        )
        .expect("queries");
    assert_eq!(q.rows.len(), 4);
    for r in &q.rows {
        let (model, user) = (r[0].as_str().expect("model"), r[1].as_str().expect("user"));
        let line = h
            .model(model)
            .unwrap_or_else(|| panic!("no line for {model}"));
        let got = line
            .per_user
            .iter()
            .find(|(u, _)| u == user)
            .map(|(_, v)| *v)
            .unwrap_or_else(|| panic!("{model} has no value for {user}"));
        assert!((got - float(&r[2])).abs() < 1e-12, "{model} {user}");
    }
    for m in &h.models {
        let mean = m.per_user.iter().map(|(_, v)| v).sum::<f64>() / m.per_user.len() as f64;
        assert!((m.mean.expect("a mean") - mean).abs() < 1e-12);
    }

    // The declared test over two users: W+ is the rank sum of the positive differences.
    let t = &h.tests[0];
    assert_eq!(
        (t.model.as_str(), t.against.as_str(), t.n),
        ("tcn", "rf", 2)
    );
    assert!((t.smallest_p - 0.25).abs() < 1e-12);
    let diffs: Vec<f64> = h
        .model("tcn")
        .expect("tcn")
        .per_user
        .iter()
        .zip(&h.model("rf").expect("rf").per_user)
        .map(|((_, a), (_, b))| a - b)
        .collect();
    assert_eq!(t.higher, diffs.iter().filter(|d| **d > 0.0).count());
    if diffs.iter().all(|d| *d != 0.0) && diffs[0].abs() != diffs[1].abs() {
        let (small, large) = if diffs[0].abs() < diffs[1].abs() {
            (diffs[0], diffs[1])
        } else {
            (diffs[1], diffs[0])
        };
        let w_plus = f64::from(u8::from(small > 0.0)) + 2.0 * f64::from(u8::from(large > 0.0));
        assert_eq!(t.statistic, Some(w_plus));
        // Exact one-sided: P(W+ >= w) over the 4 equally likely sign patterns.
        let at_least = [0.0, 1.0, 2.0, 3.0]
            .iter()
            .filter(|w| **w >= w_plus)
            .count();
        assert!((t.p.expect("p") - at_least as f64 / 4.0).abs() < 1e-12);
    }

    // δ is the registry's, and the future offsets are the TCN's curve over users.
    let w = h.window.as_ref().expect("the TCN has a target window");
    assert_eq!(w.model, "tcn");
    let delta = reg.delta("tiny-real", Some("tcn")).expect("δ");
    assert_eq!(w.delta.map(|(d, _)| i64::from(d)), Some(delta.offset));
    assert_eq!(
        w.points.iter().map(|p| p.offset).collect::<Vec<_>>(),
        headline::FUTURE_OFFSETS
    );
    for p in &w.points {
        let q = reg
            .query(&format!(
                "SELECT metric, avg(value) FROM experiment_metrics WHERE experiment = 'tiny-real' \
                 AND model = 'tcn' AND class = 'macro' AND \"offset\" = {} \
                 AND metric IN ('auroc', 'auroc_repeat') GROUP BY 1 ORDER BY 1",
                p.offset
            ))
            .expect("queries");
        assert_eq!(q.rows.len(), 2, "offset {}", p.offset);
        assert!((p.auroc.expect("auroc") - float(&q.rows[0][1])).abs() < 1e-12);
        let repeat = p
            .repeats
            .iter()
            .find(|(m, _)| m == "tcn")
            .and_then(|(_, v)| *v);
        assert!((repeat.expect("tcn's repeat") - float(&q.rows[1][1])).abs() < 1e-12);
        assert!(p.repeats.iter().any(|(m, v)| m == "rf" && v.is_some()));
    }

    // The suit replay pooled over both TCNs, as suit_steps holds it.
    let s = h.suit.as_ref().expect("a suit replay");
    let q = reg
        .query(
            "SELECT count(*), count(truth), avg(CAST(correct AS DOUBLE)) FROM suit_steps \
             WHERE experiment = 'tiny-real'",
        )
        .expect("queries");
    assert_eq!(i64::try_from(s.steps).ok(), q.rows[0][0].as_i64());
    assert_eq!(i64::try_from(s.scored).ok(), q.rows[0][1].as_i64());
    assert!((s.accuracy.expect("accuracy") - float(&q.rows[0][2])).abs() < 1e-12);
    let (_, share) = s.majority.as_ref().expect("a commonest class");
    assert!((1.0 / 3.0..=1.0).contains(share), "{share}");
    assert_eq!(
        s.per_user
            .iter()
            .map(|(u, _, _)| u.as_str())
            .collect::<Vec<_>>(),
        ["p01", "p02"]
    );

    // Five claims, each decided or said to be undecidable, and the block names them.
    assert_eq!(h.effects.len(), 5);
    let text = h.to_string();
    for want in [
        "tiny-real on data/hugadb-v1: 2 held-out users (p01, p02), seed 0",
        "n = 2 users: the smallest exact p is 1/4 = 0.25",
        "suit pipeline (tcn replayed",
        "the paper's effects in these numbers:",
    ] {
        assert!(text.contains(want), "missing {want:?} in\n{text}");
    }
}
