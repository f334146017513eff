//! Experiment specs end to end: the committed experiments, every kind of bad input with its
//! exact located message, sweep expansion, and run identity.

use gaitcast_spec::{
    Arm, DatasetFacts, DeltaRule, FoldSpec, ModelSpec, PlanContext, RunPlan, RunProtocol,
    SequenceFacts, Spec, SpecError, Update,
};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

const FILE: &str = "experiments/x.yaml";

/// A valid spec with known line numbers; bad cases edit one line.
const BASE: &str = "\
name: t
dataset:
  path: data/synthetic
  features: [left_thigh_angle, right_thigh_angle]
window:
  target-half: 60
folds: leave-one-user-out
seeds: [0, 1]
models:
  tcn:
    arch: tcn
    kernel: 5
    channels: [16, 32, 64]
    dilations: [1, 2, 4]
    lr: 1.0e-3
  rf:
    arch: random-forest
    trees: 10
";

fn parse(yaml: &str) -> Result<Spec, SpecError> {
    Spec::parse(yaml, FILE)
}

/// The error text of a spec that must fail.
fn error(yaml: &str) -> String {
    match parse(yaml) {
        Ok(_) => panic!("expected an error for:\n{yaml}"),
        Err(e) => e.to_string(),
    }
}

/// `BASE` with `from` replaced by `to` (which must occur).
fn edit(from: &str, to: &str) -> String {
    assert!(BASE.contains(from), "BASE has no {from:?}");
    BASE.replacen(from, to, 1)
}

fn users(n: usize) -> Vec<String> {
    (1..=n).map(|i| format!("u{i:02}")).collect()
}

/// The synthetic paper-protocol dataset: 5 users × 6 sequences.
fn synthetic() -> DatasetFacts {
    let users = users(5);
    DatasetFacts {
        fingerprint: "synthetic-fingerprint".into(),
        features: [
            "left_thigh_angle",
            "right_thigh_angle",
            "left_thigh_velocity",
            "right_thigh_velocity",
        ]
        .map(String::from)
        .to_vec(),
        sequences_per_user: users.iter().map(|u| (u.clone(), 6)).collect(),
        sequences: SequenceFacts::numbered(&users, 6),
        users,
        min_sequence_len: 2000,
    }
}

/// HuGaDB v1 as imported: 15 participants, 4 to 14 sequences each.
fn hugadb() -> DatasetFacts {
    let counts = [
        ("p01", 9),
        ("p02", 4),
        ("p03", 14),
        ("p04", 8),
        ("p05", 10),
        ("p06", 13),
        ("p07", 13),
        ("p08", 11),
        ("p09", 8),
        ("p12", 9),
        ("p13", 9),
        ("p14", 9),
        ("p15", 8),
        ("p16", 9),
        ("p18", 9),
    ];
    DatasetFacts {
        fingerprint: "hugadb-fingerprint".into(),
        features: ["left_thigh_angle", "right_thigh_angle"]
            .map(String::from)
            .to_vec(),
        users: counts.iter().map(|(u, _)| u.to_string()).collect(),
        min_sequence_len: 900,
        sequences_per_user: counts.iter().map(|(u, n)| (u.to_string(), *n)).collect(),
        // As HuGaDB's files: level walking and one stair direction, ascent and descent in turn.
        sequences: counts
            .iter()
            .flat_map(|(u, n)| {
                SequenceFacts::numbered(&[u.to_string()], *n)
                    .into_iter()
                    .enumerate()
                    .map(|(i, mut s)| {
                        s.class_samples
                            .insert(if i % 2 == 0 { "SD" } else { "SA" }.to_string(), 0);
                        s
                    })
            })
            .collect(),
    }
}

fn plan(spec: &Spec, data: &DatasetFacts) -> Vec<RunPlan> {
    spec.plan(&PlanContext::new(data, "test-version"))
        .expect("plans")
}

fn ids(runs: &[RunPlan]) -> Vec<String> {
    runs.iter().map(|r| r.id.to_string()).collect()
}

/// The committed experiment `experiments/<stem>.yaml`, loaded and validated.
fn load(stem: &str) -> Spec {
    Spec::load(&experiments_dir().join(format!("{stem}.yaml"))).unwrap_or_else(|e| panic!("{e}"))
}

fn experiments_dir() -> PathBuf {
    std::path::PathBuf::from(
        std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_else(|| env!("CARGO_MANIFEST_DIR").into()),
    )
    .join("../../experiments")
}

// ---- the committed experiments ----------------------------------------------------------

/// The HuGaDB self-labelling experiments plan their declared size: 14 new users (stair pairs:
/// p02 has two), six orderings and two arms for the main protocol, six users and two orderings
/// for the retraining beside it, one arm for the diagnostic one; δ is chosen in each run, so
/// planning needs no other experiment.
#[test]
fn the_hugadb_self_labelling_experiments_plan_their_declared_runs() {
    let plan = |stem: &str| -> BTreeSet<_> {
        let spec = Spec::load(&experiments_dir().join(format!("{stem}.yaml")))
            .unwrap_or_else(|e| panic!("{e}"));
        let data = hugadb();
        spec.plan(&PlanContext::new(&data, "test-version"))
            .unwrap_or_else(|e| panic!("{e}"))
            .into_iter()
            .map(|r| r.id.to_string())
            .collect()
    };
    let full = plan("hugadb-self-labelling");
    let retrain = plan("hugadb-self-labelling-retrain");
    let walking = plan("hugadb-self-labelling-walking");
    assert_eq!(full.len(), 14 * 6 * 2);
    assert_eq!(retrain.len(), 6 * 2 * 2);
    assert_eq!(walking.len(), 14 * 6);
    assert!(full.is_disjoint(&retrain) && full.is_disjoint(&walking));
    let spec = load("hugadb-self-labelling");
    let tests = spec.days_tests().expect("declared tests");
    assert_eq!(tests.improves.len(), 2);
    assert_eq!(tests.versus[0].days, [1, 2]);
    assert_eq!(tests.versus[0].margin, 0.01);
}

/// The quickstart's real-data experiment plans exactly the four folds it names (the first users
/// in id order), two models each, and every one of its runs is a run of the headline experiment:
/// the full run later recomputes none of them.
#[test]
fn the_quick_hugadb_folds_are_runs_of_the_headline_experiment() {
    let data = hugadb();
    let quick = plan(&load("quick-hugadb"), &data);
    let full = plan(&load("hugadb-current-time"), &data);
    assert_eq!(quick.len(), 2 * 4);
    let folds: BTreeSet<String> = quick
        .iter()
        .map(|r| match &r.fold {
            FoldSpec::LeaveOneUserOut { test_user } => test_user.clone(),
            other => panic!("not a leave-one-user-out fold: {other:?}"),
        })
        .collect();
    assert_eq!(folds, ["p01", "p02", "p03", "p04"].map(String::from).into());
    let models: BTreeSet<_> = quick.iter().map(|r| r.model.as_str()).collect();
    assert_eq!(models, ["rf", "tcn"].into_iter().collect());
    let full_ids: BTreeSet<String> = ids(&full).into_iter().collect();
    let missing: Vec<_> = ids(&quick)
        .into_iter()
        .filter(|id| !full_ids.contains(id))
        .collect();
    assert!(
        missing.is_empty(),
        "quick-hugadb runs not in hugadb-current-time: {missing:?}"
    );
}

/// `paper-current-time-banded` shares every TCN and RF run of `paper-current-time` (same ids),
/// and differs only in its Transformer: the banded design with one decoder layer.
#[test]
fn paper_current_time_banded_shares_the_full_protocols_tcn_and_rf_runs() {
    let data = hugadb();
    let banded = plan(&load("paper-current-time-banded"), &data);
    let full = plan(&load("paper-current-time"), &data);
    assert_eq!(banded.len(), 3 * 15 * 3);
    let others = |runs: &[RunPlan], transformer: bool| -> BTreeSet<String> {
        runs.iter()
            .filter(|r| (r.model.as_str() == "transformer") == transformer)
            .map(|r| r.id.to_string())
            .collect()
    };
    assert_eq!(others(&banded, false), others(&full, false));
    assert!(others(&banded, true).is_disjoint(&others(&full, true)));
    let transformer = banded
        .iter()
        .find(|r| r.model.as_str() == "transformer")
        .expect("a transformer run");
    let model = &transformer.config["model"];
    assert_eq!(model["design"], "banded");
    assert_eq!(model["decoder-layers"], 1);
    assert_eq!(model["d-model"], 32);
}

#[test]
fn every_committed_experiment_parses_validates_and_plans() {
    let mut seen = BTreeSet::new();
    for entry in std::fs::read_dir(experiments_dir()).expect("experiments/") {
        let path = entry.expect("entry").path();
        if path.extension().and_then(|e| e.to_str()) != Some("yaml") {
            continue;
        }
        let stem = path
            .file_stem()
            .and_then(|s| s.to_str())
            .expect("utf-8 name")
            .to_string();
        let spec = Spec::load(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(
            spec.name(),
            stem,
            "the name of {} is its file stem",
            path.display()
        );
        let data = if spec.dataset().path == "data/synthetic" {
            synthetic()
        } else {
            // The HuGaDB imports: causal (default) and zero-phase processing share the facts
            // that planning reads (users, sequences, features).
            assert!(
                ["data/hugadb-v1", "data/hugadb-v1-zero-phase"]
                    .contains(&spec.dataset().path.as_str()),
                "{}",
                spec.dataset().path
            );
            hugadb()
        };
        spec.validate_against(&data)
            .unwrap_or_else(|e| panic!("{e}"));
        let ctx = PlanContext {
            delta: Some(-10),
            ..PlanContext::new(&data, "test-version")
        };
        let runs = spec.plan(&ctx).unwrap_or_else(|e| panic!("{e}"));
        assert!(!runs.is_empty(), "{stem} plans no run");
        let unique: BTreeSet<_> = runs.iter().map(|r| r.id.clone()).collect();
        assert_eq!(unique.len(), runs.len(), "{stem}: run ids are unique");
        seen.insert(stem);
    }
    let expected = [
        "hugadb-current-time",
        "hugadb-epoch-cost",
        "hugadb-selected",
        "hugadb-kernel-check",
        "hugadb-transformer-check",
        "hugadb-zero-phase",
        "hugadb-current-time-short",
        "hugadb-self-labelling",
        "hugadb-self-labelling-control",
        "hugadb-self-labelling-retrain",
        "hugadb-self-labelling-walking",
        "paper-current-time",
        "paper-current-time-banded",
        "paper-self-labelling",
        "paper-target-window",
        "quick-current-time",
        "quick-hugadb",
        "quick-self-labelling",
        "quick-self-labelling-finetune",
        "quick-sweep",
        "quick-sweep-halving",
        "quick-target-window",
    ];
    assert_eq!(seen, expected.map(String::from).into_iter().collect());
}

#[test]
fn halving_is_no_part_of_a_runs_identity_and_is_checked() {
    let full = load("quick-sweep");
    let halved = load("quick-sweep-halving");
    assert_eq!(full.halving(), None);
    assert_eq!(
        halved.halving(),
        Some(gaitcast_spec::Halving {
            min_epochs: 1,
            eta: 2
        })
    );
    let runs = plan(&halved, &hugadb());
    assert_eq!(runs.len(), 64, "16 variants x 4 folds");
    assert_eq!(ids(&runs), ids(&plan(&full, &hugadb())));

    let with = |halving: &str| {
        format!("{BASE}sweep:\n  grid:\n    tcn.lr: [1.0e-3, 3.0e-3]\n  halving: {halving}\n")
    };
    assert!(
        parse(&with("{ min-epochs: 2 }")).is_ok(),
        "eta defaults to 2"
    );
    assert!(
        error(&with("{ min-epochs: 0, eta: 2 }"))
            .contains("sweep.halving.min-epochs: min-epochs must be at least 1"),
        "{}",
        error(&with("{ min-epochs: 0, eta: 2 }"))
    );
    assert!(
        error(&with("{ min-epochs: 1, eta: 1 }"))
            .contains("sweep.halving.eta: eta must be at least 2")
    );
    assert!(error(&with("{ min-epochs: 1, rate: 2 }")).contains("unknown field `rate`"));
    // Only the forest swept: nothing to halve.
    let forest =
        format!("{BASE}sweep:\n  grid:\n    rf.trees: [5, 10]\n  halving: {{ min-epochs: 1 }}\n");
    assert!(
        error(&forest).contains("halving needs a network model"),
        "{}",
        error(&forest)
    );
}

#[test]
fn committed_experiments_plan_the_papers_run_counts() {
    // 3 models × 1 seed × 5 leave-one-user-out folds.
    assert_eq!(plan(&load("quick-current-time"), &synthetic()).len(), 15);
    assert_eq!(plan(&load("quick-target-window"), &synthetic()).len(), 15);
    // 2 new users × 1 ordering × 3 arms.
    let quick = plan(&load("quick-self-labelling"), &synthetic());
    assert_eq!(quick.len(), 6);
    assert!(quick.iter().any(|r| matches!(
        &r.protocol,
        RunProtocol::SelfLabellingDays { arm: Arm::Thresholded { delta: DeltaRule::Offset(-10), threshold }, .. }
            if *threshold == 0.9
    )));
    assert!(quick.iter().all(|r| matches!(
        r.protocol,
        RunProtocol::SelfLabellingDays {
            update: Update::Retrain,
            ..
        }
    )));
    // The same with fine-tuning: as many runs, other ids, 2 epochs at 3e-4 from day 1 on.
    let tuned = plan(&load("quick-self-labelling-finetune"), &synthetic());
    assert_eq!(tuned.len(), 6);
    assert!(tuned.iter().all(|r| matches!(
        r.protocol,
        RunProtocol::SelfLabellingDays {
            update: Update::FineTune { epochs: 2, lr, .. },
            ..
        } if lr == 3e-4
    )));
    let quick_ids: BTreeSet<String> = ids(&quick).into_iter().collect();
    assert!(ids(&tuned).iter().all(|id| !quick_ids.contains(id)));
    // 3 models × 3 seeds × 15 users.
    assert_eq!(
        plan(&load("paper-current-time"), &hugadb()).len(),
        3 * 3 * 15
    );
    // The paper's protocol: δ from the window experiment; p02 (4 sequences) is never the new
    // user. 14 users × 6 orderings × 2 arms.
    let sl = load("paper-self-labelling");
    let data = hugadb();
    let err = sl
        .plan(&PlanContext::new(&data, "v"))
        .expect_err("delta is not resolved");
    assert_eq!(
        err.to_string(),
        "experiments/paper-self-labelling.yaml:31:5: protocol.self-labelling-days.delta: delta comes from experiment `paper-target-window`: planning needs its value (PlanContext::delta)"
            .replace("experiments/", &format!("{}/", experiments_dir().display()))
    );
    let ctx = PlanContext {
        delta: Some(-10),
        ..PlanContext::new(&data, "v")
    };
    let runs = sl.plan(&ctx).expect("plans");
    assert_eq!(runs.len(), 14 * 6 * 2);
    assert!(runs.iter().all(|r| r.fold
        != FoldSpec::LeaveOneUserOut {
            test_user: "p02".into()
        }));
    // On the synthetic data, 5 users: the paper's 30 runs per arm.
    let synth = Spec::parse(
        &std::fs::read_to_string(experiments_dir().join("paper-self-labelling.yaml"))
            .expect("read")
            .replace("data/hugadb-v1", "data/synthetic"),
        "paper-self-labelling.yaml",
    )
    .expect("parses");
    let synth_data = synthetic();
    let runs = synth
        .plan(&PlanContext {
            delta: Some(-10),
            ..PlanContext::new(&synth_data, "v")
        })
        .expect("plans");
    assert_eq!(runs.len(), 60);
}

// ---- bad input: exact, located messages --------------------------------------------------

#[test]
fn the_base_spec_is_valid() {
    let spec = parse(BASE).expect("valid");
    assert_eq!(plan(&spec, &synthetic()).len(), 2 * 2 * 5);
}

#[test]
fn unknown_fields_are_rejected_at_their_line() {
    assert_eq!(
        error(&edit("    kernel: 5\n", "    kernel: 5\n    kernal: 3\n")),
        "experiments/x.yaml:13:5: models.tcn.kernal: unknown field `kernal`, expected one of `channels`, `kernel`, `dilations`, `dropout`, `weight-norm`, `train-kernel`, `lr`, `weight-decay`, `epochs`, `batch`, `crop`, `max-steps-per-epoch`, `grad-clip`, `val-users`, `validation`, `min-epochs`, `patience`, `min-delta`, `augment`"
    );
    assert_eq!(
        error(&edit("seeds: [0, 1]\n", "seeds: [0, 1]\nseed: 3\n")),
        "experiments/x.yaml:9:1: seed: unknown field `seed`, expected one of `name`, `description`, `dataset`, `test-dataset`, `window`, `folds`, `seeds`, `models`, `sweep`, `protocol`, `store-predictions`, `compare`, `days-tests`, `resources`, `select`"
    );
    assert_eq!(
        error(&edit(
            "  target-half: 60\n",
            "  target-half: 60\n  target_half: 60\n"
        )),
        "experiments/x.yaml:7:3: window.target_half: unknown field `target_half`, expected `target-half` or `edge`"
    );
    assert_eq!(
        error(&edit(
            "folds: leave-one-user-out",
            "folds: { k-fold: { k: 2, sede: 1 } }"
        )),
        "experiments/x.yaml:7:26: folds.k-fold.sede: unknown field `sede`, expected `k` or `seed`"
    );
}

#[test]
fn wrong_types_are_named() {
    assert_eq!(
        error(&edit("kernel: 5", "kernel: five")),
        "experiments/x.yaml:12:5: models.tcn.kernel: invalid type: string \"five\", expected an integer"
    );
    assert_eq!(
        error(&edit("seeds: [0, 1]", "seeds: [0, -1]")),
        "experiments/x.yaml:8:12: seeds[1]: invalid value: integer `-1`, expected a non-negative integer"
    );
    assert_eq!(
        error(&edit("folds: leave-one-user-out", "folds: leave-one-out")),
        "experiments/x.yaml:7:1: folds: unknown variant `leave-one-out`, expected one of `leave-one-user-out`, `k-fold`, `explicit`, `leave-one-user-out-subset`"
    );
    assert_eq!(
        error(&edit("  path: data/synthetic\n", "")),
        "experiments/x.yaml:2:1: dataset: missing field `path`"
    );
}

#[test]
fn impossible_model_values() {
    assert_eq!(
        error(&edit("kernel: 5", "kernel: 0")),
        "experiments/x.yaml:12:5: models.tcn.kernel: kernel must be >= 1, got 0"
    );
    assert_eq!(
        error(&edit("channels: [16, 32, 64]", "channels: []")),
        "experiments/x.yaml:13:5: models.tcn.channels: channels must not be empty"
    );
    assert_eq!(
        error(&edit("dilations: [1, 2, 4]", "dilations: [1, 2]")),
        "experiments/x.yaml:14:5: models.tcn.dilations: dilations has 2 entries but channels has 3 (one dilation per residual block)"
    );
    assert_eq!(
        error(&edit("channels: [16, 32, 64]", "channels: [16, 0, 64]")),
        "experiments/x.yaml:13:20: models.tcn.channels[1]: channels[1] must be >= 1, got 0"
    );
    assert_eq!(
        error(&edit("lr: 1.0e-3", "lr: 0")),
        "experiments/x.yaml:15:5: models.tcn.lr: lr must be > 0, got 0"
    );
    assert_eq!(
        error(&edit("lr: 1.0e-3", "lr: -1.0e-3")),
        "experiments/x.yaml:15:5: models.tcn.lr: lr must be > 0, got -0.001"
    );
    assert_eq!(
        error(&edit("arch: random-forest", "arch: lstm")),
        "experiments/x.yaml:17:5: models.rf.arch: unknown arch `lstm`, expected one of `tcn`, `transformer`, `random-forest`"
    );
    assert_eq!(
        error(&edit("    arch: random-forest\n", "")),
        "experiments/x.yaml:16:3: models.rf: missing field `arch` (one of `tcn`, `transformer`, `random-forest`)"
    );
}

#[test]
fn the_train_kernel_is_checked_at_its_line_and_only_burn_changes_run_ids() {
    assert_eq!(
        error(&edit("kernel: 5", "kernel: 5\n    train-kernel: tch")),
        "experiments/x.yaml:13:5: models.tcn.train-kernel: train-kernel must be `fused` or `burn`, got `tch`"
    );
    let data = synthetic();
    let base = ids(&plan(&parse(BASE).expect("valid"), &data));
    let fused = ids(&plan(
        &parse(&edit("kernel: 5", "kernel: 5\n    train-kernel: fused")).expect("valid"),
        &data,
    ));
    assert_eq!(fused, base, "the default kernel written out keeps every id");
    let burn = plan(
        &parse(&edit("kernel: 5", "kernel: 5\n    train-kernel: burn")).expect("valid"),
        &data,
    );
    let base_runs = plan(&parse(BASE).expect("valid"), &data);
    for (b, r) in burn.iter().zip(&base_runs) {
        assert_eq!(b.model, r.model);
        if b.model == "tcn" {
            assert_ne!(b.id, r.id, "burn's TCN runs are runs of their own");
        } else {
            assert_eq!(b.id, r.id, "the forest's runs are unchanged");
        }
    }
}

#[test]
fn every_problem_is_reported_at_once_in_file_order() {
    let yaml = edit("kernel: 5", "kernel: 0").replace("seeds: [0, 1]", "seeds: []");
    assert_eq!(
        error(&yaml),
        "experiments/x.yaml:8:1: seeds: seeds must list at least one seed\n\
         experiments/x.yaml:12:5: models.tcn.kernel: kernel must be >= 1, got 0"
    );
}

#[test]
fn impossible_window_and_seed_values() {
    assert_eq!(
        error(&edit("target-half: 60", "target-half: -1")),
        "experiments/x.yaml:6:3: window.target-half: target-half must be >= 0, got -1"
    );
    assert_eq!(
        error(&edit("target-half: 60", "target-half: 5000")),
        "experiments/x.yaml:6:3: window.target-half: target-half must be <= 900, got 5000"
    );
    assert_eq!(
        error(&edit("seeds: [0, 1]", "seeds: []")),
        "experiments/x.yaml:8:1: seeds: seeds must list at least one seed"
    );
    assert_eq!(
        error(&edit("seeds: [0, 1]", "seeds: [0, 1, 0]")),
        "experiments/x.yaml:8:15: seeds[2]: seed 0 is listed twice"
    );
}

#[test]
fn sweep_paths_must_name_a_model_and_a_parameter() {
    let with_sweep = |sweep: &str| format!("{BASE}sweep:\n{sweep}");
    assert_eq!(
        error(&with_sweep("  grid:\n    cnn.lr: [1.0e-3]\n")),
        "experiments/x.yaml:21:5: sweep.grid.\"cnn.lr\": no model named `cnn` (models: tcn, rf)"
    );
    assert_eq!(
        error(&with_sweep("  grid:\n    tcn.lrate: [1.0e-3]\n")),
        "experiments/x.yaml:21:5: sweep.grid.\"tcn.lrate\": model `tcn` (tcn) has no parameter `lrate`"
    );
    assert_eq!(
        error(&with_sweep("  grid:\n    rf.kernel: [3]\n")),
        "experiments/x.yaml:21:5: sweep.grid.\"rf.kernel\": model `rf` (random-forest) has no parameter `kernel`"
    );
    assert_eq!(
        error(&with_sweep(
            "  random:\n    count: 3\n    seed: 0\n    params:\n      tcn.augment.gainz: { uniform: [0, 0.2] }\n"
        )),
        "experiments/x.yaml:24:7: sweep.random.params.\"tcn.augment.gainz\": model `tcn` (tcn) has no parameter `augment.gainz`"
    );
    // A swept value is checked like a written one, and reported at the value.
    assert_eq!(
        error(&with_sweep("  grid:\n    tcn.kernel: [3, 0]\n")),
        "experiments/x.yaml:21:21: sweep.grid.\"tcn.kernel\"[1]: models.tcn.kernel: kernel must be >= 1, got 0"
    );
    assert_eq!(
        error(&with_sweep("  grid:\n    tcn.channels: [[16, 32]]\n")),
        "experiments/x.yaml:21:20: sweep.grid.\"tcn.channels\"[0]: models.tcn.dilations: dilations has 3 entries but channels has 2 (one dilation per residual block)"
    );
    assert_eq!(
        error(&with_sweep(
            "  random:\n    count: 3\n    seed: 0\n    params:\n      tcn.lr: { log-uniform: [0, 1.0e-2] }\n"
        )),
        "experiments/x.yaml:24:17: sweep.random.params.\"tcn.lr\".log-uniform: log-uniform needs low > 0, got 0"
    );
}

const DAYS: &str = "\
protocol:
  self-labelling-days:
    days: 3
    sequences-per-day: 2
    arms: [ground-truth, self-label, thresholded]
    threshold: 0.9
    delta: -10
";

fn days(edit_from: &str, edit_to: &str) -> String {
    let base = BASE.replace("  rf:\n    arch: random-forest\n    trees: 10\n", "");
    assert!(DAYS.contains(edit_from));
    format!("{base}{}", DAYS.replacen(edit_from, edit_to, 1))
}

#[test]
fn impossible_protocol_values() {
    parse(&days("", "")).expect("the days protocol is valid");
    assert_eq!(
        error(&days("threshold: 0.9", "threshold: 1.5")),
        "experiments/x.yaml:21:5: protocol.self-labelling-days.threshold: threshold must be in (0, 1], got 1.5"
    );
    assert_eq!(
        error(&days("threshold: 0.9", "threshold: 0")),
        "experiments/x.yaml:21:5: protocol.self-labelling-days.threshold: threshold must be in (0, 1], got 0"
    );
    assert_eq!(
        error(&days("delta: -10", "delta: -70")),
        "experiments/x.yaml:22:5: protocol.self-labelling-days.delta: delta must be in [-60, 60] (the target window), got -70"
    );
    assert_eq!(
        error(&days("delta: -10", "delta: { from-experment: x }")),
        "experiments/x.yaml:22:5: protocol.self-labelling-days.delta: unknown field `from-experment`, expected `from-experiment`"
    );
    assert_eq!(
        error(&days(
            "arms: [ground-truth, self-label, thresholded]",
            "arms: [ground-truth, oracle]"
        )),
        "experiments/x.yaml:20:26: protocol.self-labelling-days.arms[1]: unknown variant `oracle`, expected one of `ground-truth`, `self-label`, `self-label-walking`, `unlabelled`, `thresholded`"
    );
    assert_eq!(
        error(&days("delta: -10", "delta: yesterday")),
        "experiments/x.yaml:22:5: protocol.self-labelling-days.delta: delta `yesterday`: expected an offset such as -10, day0-validation, or { from-experiment: <name> }"
    );
    assert_eq!(
        error(
            &days("days: 3", "days: 3\n    groups: stair-pairs")
                .replace("sequences-per-day: 2", "sequences-per-day: 3")
        ),
        "experiments/x.yaml:20:5: protocol.self-labelling-days.sequences-per-day: groups: stair-pairs puts two sequences in every day (one with stair ascent, one with stair descent), got sequences-per-day = 3"
    );
    assert_eq!(
        error(&days(
            "days: 3",
            "days: 3\n    new-users-from: test-dataset"
        )),
        "experiments/x.yaml:19:5: protocol.self-labelling-days.new-users-from: new-users-from: test-dataset needs a test-dataset (the recordings of the new users)"
    );
    // The forest cannot label at δ ≠ 0.
    let with_rf = format!("{BASE}{DAYS}");
    assert_eq!(
        error(&with_rf),
        "experiments/x.yaml:16:3: models.rf: random-forest estimates only the current step (offset 0), so it cannot self-label at delta = -10"
    );
}

#[test]
fn checks_against_the_dataset() {
    let data = synthetic();
    let check = |yaml: &str| {
        parse(yaml)
            .expect("valid without data")
            .validate_against(&data)
            .expect_err("invalid for the data")
            .to_string()
    };
    assert_eq!(
        check(&edit("right_thigh_angle]", "right_shin_angle]")),
        "experiments/x.yaml:4:32: dataset.features[1]: feature `right_shin_angle` is not in the dataset (it has: left_thigh_angle, right_thigh_angle, left_thigh_velocity, right_thigh_velocity)"
    );
    assert_eq!(
        check(&edit(
            "folds: leave-one-user-out",
            "folds: { k-fold: { k: 7, seed: 0 } }"
        )),
        "experiments/x.yaml:7:20: folds.k-fold.k: k = 7 is more than the 5 users of the dataset"
    );
    let short = DatasetFacts {
        min_sequence_len: 100,
        ..synthetic()
    };
    let err = parse(BASE)
        .expect("valid")
        .validate_against(&short)
        .expect_err("too short")
        .to_string();
    assert_eq!(
        err,
        "experiments/x.yaml:6:3: window.target-half: the target window (2N+1 = 121 samples) is longer than the shortest sequence (100 samples)"
    );
    let tiny = DatasetFacts {
        min_sequence_len: 50,
        ..synthetic()
    };
    let err = parse(&edit("target-half: 60", "target-half: 10"))
        .expect("valid")
        .validate_against(&tiny)
        .expect_err("windows too long")
        .to_string();
    assert_eq!(
        err,
        "experiments/x.yaml:10:3: models.tcn: the input window (57 samples) is longer than the shortest sequence (50 samples); use window.edge: pad-start or a smaller window\n\
         experiments/x.yaml:16:3: models.rf: the input window (60 samples) is longer than the shortest sequence (50 samples); use window.edge: pad-start or a smaller window"
    );
    // The days protocol needs users with days × sequences-per-day sequences.
    let few = DatasetFacts {
        sequences_per_user: data.users.iter().map(|u| (u.clone(), 4)).collect(),
        sequences: SequenceFacts::numbered(&data.users, 4),
        ..synthetic()
    };
    let err = parse(&days("", ""))
        .expect("valid")
        .validate_against(&few)
        .expect_err("too few sequences")
        .to_string();
    assert_eq!(
        err,
        "experiments/x.yaml:18:5: protocol.self-labelling-days.days: no user has the 6 sequences that 3 days × 2 per day need (the most is 4)"
    );
}

#[test]
fn syntax_errors_and_duplicate_keys_are_located() {
    assert_eq!(
        error(&edit("seeds: [0, 1]\n", "seeds: [0, 1]\n seed: 2\n")),
        "experiments/x.yaml:9:2: YAML syntax: did not find expected key, while parsing a block mapping"
    );
    assert_eq!(
        error(&edit("seeds: [0, 1]\n", "seeds: [0, 1]\nseeds: [2]\n")),
        "experiments/x.yaml:9:1: seeds: duplicate key (first written on line 8)"
    );
    assert_eq!(
        error(""),
        "experiments/x.yaml:1:1: the file is empty: an experiment needs name, dataset, seeds and models"
    );
}

// ---- sweeps ---------------------------------------------------------------------------------

fn tcn_variants(spec: &Spec) -> Vec<&gaitcast_spec::Variant> {
    spec.variants()
        .iter()
        .filter(|v| v.model == "tcn")
        .collect()
}

#[test]
fn grid_is_the_cartesian_product() {
    let spec = parse(&format!(
        "{BASE}sweep:\n  grid:\n    tcn.lr: [1.0e-3, 3.0e-4]\n    tcn.channels: [[16, 32, 64], [8, 16, 32], [32, 64, 128]]\n"
    ))
    .expect("valid");
    let tcn = tcn_variants(&spec);
    assert_eq!(tcn.len(), 6);
    let points: BTreeSet<String> = tcn
        .iter()
        .map(|v| format!("{} {}", v.sweep["tcn.lr"], v.sweep["tcn.channels"]))
        .collect();
    assert_eq!(points.len(), 6);
    // The forest is not swept: one variant. Runs: (6 + 1) × 2 seeds × 5 folds.
    assert_eq!(spec.variants().len(), 7);
    assert_eq!(plan(&spec, &synthetic()).len(), 7 * 2 * 5);
    // Axes of different models are projected per model: 2 TCN variants and 3 forests.
    let spec = parse(&format!(
        "{BASE}sweep:\n  grid:\n    tcn.lr: [1.0e-3, 3.0e-4]\n    rf.trees: [10, 50, 100]\n"
    ))
    .expect("valid");
    assert_eq!(tcn_variants(&spec).len(), 2);
    assert_eq!(spec.variants().len(), 5);
    // A repeated value resolves to the same configuration and is kept once.
    let spec = parse(&format!(
        "{BASE}sweep:\n  grid:\n    tcn.lr: [1.0e-3, 0.001]\n"
    ))
    .expect("valid");
    assert_eq!(tcn_variants(&spec).len(), 1);
}

fn random(count: usize, seed: u64) -> Spec {
    parse(&format!(
        "{BASE}sweep:\n  random:\n    count: {count}\n    seed: {seed}\n    params:\n      tcn.lr: {{ log-uniform: [1.0e-4, 1.0e-2] }}\n      tcn.dropout: {{ uniform: [0, 0.3] }}\n      tcn.epochs: {{ int-uniform: [5, 50] }}\n      tcn.channels: {{ choice: [[16, 32, 64], [32, 64, 128]] }}\n"
    ))
    .expect("valid")
}

#[test]
fn random_sweep_is_seeded_and_honours_count() {
    let a = random(8, 7);
    let tcn = tcn_variants(&a);
    assert_eq!(tcn.len(), 8);
    for v in &tcn {
        let ModelSpec::Tcn(t) = &v.spec else {
            panic!("a tcn")
        };
        assert!(
            (1e-4..=1e-2).contains(&t.training.lr),
            "lr {}",
            t.training.lr
        );
        assert!((0.0..=0.3).contains(&t.dropout));
        assert!((5..=50).contains(&t.training.epochs));
        assert!(t.channels == [16, 32, 64] || t.channels == [32, 64, 128]);
    }
    // Deterministic for a seed, different for another.
    let again = random(8, 7);
    assert_eq!(a.variants(), again.variants());
    let other = random(8, 8);
    assert_ne!(tcn_variants(&a), tcn_variants(&other));
    // A larger count extends the same stream: the first samples stay.
    let more = random(12, 7);
    assert_eq!(tcn_variants(&more)[..8], tcn_variants(&a)[..]);
    // Grid × random.
    let both = parse(&format!(
        "{BASE}sweep:\n  grid:\n    tcn.kernel: [3, 5]\n  random:\n    count: 4\n    seed: 1\n    params:\n      tcn.lr: {{ log-uniform: [1.0e-4, 1.0e-2] }}\n"
    ))
    .expect("valid");
    assert_eq!(tcn_variants(&both).len(), 8);
}

// ---- run identity -----------------------------------------------------------------------

#[test]
fn run_ids_are_stable_across_parses_and_formatting() {
    let data = synthetic();
    let first = ids(&plan(&parse(BASE).expect("valid"), &data));
    let second = ids(&plan(&parse(BASE).expect("valid"), &data));
    assert_eq!(first, second);
    // The same experiment written differently: comments, flow style, key order, description,
    // defaults written out, even another experiment name.
    let rewritten = "\
# a comment
name: renamed   # the name is not part of a run's identity
description: the same runs, written differently
seeds: [0, 1]
models:
  rf: { trees: 10, arch: random-forest, window: 60 }
  tcn: { lr: 0.001, arch: tcn, channels: [16, 32, 64], dilations: [1, 2, 4], kernel: 5, dropout: 0.1 }
folds: leave-one-user-out
window: { edge: full-window }
dataset: { features: [left_thigh_angle, right_thigh_angle], path: ./elsewhere/synthetic }
";
    let third: BTreeSet<String> = ids(&plan(&parse(rewritten).expect("valid"), &data))
        .into_iter()
        .collect();
    assert_eq!(third, first.iter().cloned().collect::<BTreeSet<_>>());
}

#[test]
fn run_ids_follow_every_resolved_parameter() {
    let data = synthetic();
    let base = plan(&parse(BASE).expect("valid"), &data);
    let by_model = |runs: &[RunPlan], m: &str| -> BTreeSet<String> {
        runs.iter()
            .filter(|r| r.model == m)
            .map(|r| r.id.to_string())
            .collect()
    };
    // A TCN parameter changes the TCN's runs only.
    let lr = plan(
        &parse(&edit("lr: 1.0e-3", "lr: 2.0e-3")).expect("valid"),
        &data,
    );
    assert!(by_model(&lr, "tcn").is_disjoint(&by_model(&base, "tcn")));
    assert_eq!(by_model(&lr, "rf"), by_model(&base, "rf"));
    // Window, features, seeds, store-predictions, fold scheme: all runs change.
    for (from, to) in [
        ("target-half: 60", "target-half: 30"),
        (
            "[left_thigh_angle, right_thigh_angle]",
            "[right_thigh_angle, left_thigh_angle]",
        ),
        ("seeds: [0, 1]", "seeds: [2, 3]"),
        (
            "folds: leave-one-user-out",
            "folds: { k-fold: { k: 5, seed: 0 } }",
        ),
    ] {
        let changed: BTreeSet<String> = ids(&plan(&parse(&edit(from, to)).expect("valid"), &data))
            .into_iter()
            .collect();
        let before: BTreeSet<String> = ids(&base).into_iter().collect();
        assert!(changed.is_disjoint(&before), "{from} -> {to} keeps ids");
    }
    let store = plan(
        &parse(&format!(
            "{BASE}store-predictions: {{ offsets: [-10, 0] }}\n"
        ))
        .expect("valid"),
        &data,
    );
    assert!(by_model(&store, "tcn").is_disjoint(&by_model(&base, "tcn")));
    // The dataset's content and the code version are part of the id.
    let other_data = DatasetFacts {
        fingerprint: "another".into(),
        ..synthetic()
    };
    let moved = plan(&parse(BASE).expect("valid"), &other_data);
    assert!(ids(&moved).iter().all(|id| !ids(&base).contains(id)));
    let spec = parse(BASE).expect("valid");
    let v2 = spec
        .plan(&PlanContext::new(&data, "another-version"))
        .expect("plans");
    assert!(ids(&v2).iter().all(|id| !ids(&base).contains(id)));
}

#[test]
fn resolved_config_is_canonical_and_complete() {
    let runs = plan(&parse(BASE).expect("valid"), &synthetic());
    let run = &runs[0];
    assert_eq!(run.model, "tcn");
    assert_eq!(
        run.fold,
        FoldSpec::LeaveOneUserOut {
            test_user: "u01".into()
        }
    );
    assert_eq!(
        run.config_text(),
        concat!(
            r#"{"dataset":{"features":["left_thigh_angle","right_thigh_angle"]},"#,
            r#""fold":{"leave-one-user-out":{"test-user":"u01"}},"format":1,"#,
            r#""model":{"arch":"tcn","augment":{"gain":0.0,"offset-deg":0.0},"batch":32,"#,
            r#""channels":[16,32,64],"crop":512,"dilations":[1,2,4],"dropout":0.1,"#,
            r#""epochs":30,"grad-clip":null,"kernel":5,"lr":0.001,"#,
            r#""max-steps-per-epoch":null,"min-delta":0.0,"name":"tcn","patience":5,"#,
            r#""val-users":1,"weight-decay":0.01,"weight-norm":false},"#,
            r#""protocol":"cross-validation","seed":0,"#,
            r#""store-predictions":{"offsets":[],"sequences":"none"},"#,
            r#""window":{"edge":"full-window","target-half":60}}"#
        )
    );
    // The value's own key order is the sorted one.
    let keys: Vec<&String> = run.config.as_object().expect("object").keys().collect();
    let mut sorted = keys.clone();
    sorted.sort();
    assert_eq!(keys, sorted);
}

#[test]
fn self_labelling_runs_carry_only_what_their_arm_uses() {
    let spec = parse(&days("", "")).expect("valid");
    let runs = plan(&spec, &synthetic());
    // 5 new users × 6 orderings (default) × 3 arms × 2 seeds.
    assert_eq!(runs.len(), 5 * 6 * 3 * 2);
    let gt: Vec<&RunPlan> = runs
        .iter()
        .filter(|r| {
            matches!(
                &r.protocol,
                RunProtocol::SelfLabellingDays {
                    arm: Arm::GroundTruth,
                    ..
                }
            )
        })
        .collect();
    assert_eq!(gt.len(), 60);
    assert!(!gt[0].config_text().contains(r#""delta":"#));
    assert!(!gt[0].config_text().contains(r#""threshold":"#));
    let sl = runs
        .iter()
        .find(|r| {
            matches!(
                &r.protocol,
                RunProtocol::SelfLabellingDays {
                    arm: Arm::SelfLabel { .. },
                    ..
                }
            )
        })
        .expect("a self-label run");
    assert!(
        sl.config_text()
            .contains(r#""arm":"self-label","days":3,"delta":-10,"#)
    );
    // Changing the threshold changes the thresholded runs only.
    let t = plan(
        &parse(&days("threshold: 0.9", "threshold: 0.8")).expect("valid"),
        &synthetic(),
    );
    let changed: Vec<bool> = runs.iter().zip(&t).map(|(a, b)| a.id != b.id).collect();
    for (run, changed) in runs.iter().zip(changed) {
        let thresholded = matches!(
            &run.protocol,
            RunProtocol::SelfLabellingDays {
                arm: Arm::Thresholded { .. },
                ..
            }
        );
        assert_eq!(changed, thresholded);
    }
}

#[test]
fn explicit_folds_and_external_test_data() {
    assert_eq!(
        error(&edit(
            "folds: leave-one-user-out",
            "folds: { explicit: { train: [u01, u02], test: [u03, u01] } }"
        )),
        "experiments/x.yaml:7:53: folds.explicit.test[1]: user `u01` is in both train and test"
    );
    let spec = parse(&edit(
        "folds: leave-one-user-out",
        "folds: { explicit: { train: [u01, u09], test: [u03] } }",
    ))
    .expect("valid without data");
    assert_eq!(
        spec.validate_against(&synthetic())
            .expect_err("u09 is unknown")
            .to_string(),
        "experiments/x.yaml:7:35: folds.explicit.train[1]: user `u09` is not in the dataset"
    );
    // External validation: the test dataset's fingerprint is part of every run's identity.
    let yaml = edit(
        "folds: leave-one-user-out\n",
        "folds: leave-one-user-out\ntest-dataset: { path: data/hugadb-v1 }\n",
    );
    let spec = parse(&yaml).expect("valid");
    let data = synthetic();
    let err = spec
        .plan(&PlanContext::new(&data, "v"))
        .expect_err("needs the test facts");
    assert_eq!(
        err.to_string(),
        "experiments/x.yaml:8:1: test-dataset: planning needs the test dataset's facts (PlanContext::test_data)"
    );
    let test = hugadb();
    let runs = spec
        .plan(&PlanContext {
            test_data: Some(&test),
            ..PlanContext::new(&data, "v")
        })
        .expect("plans");
    assert!(
        runs[0]
            .config_text()
            .contains(r#""test-dataset":{"fingerprint":"hugadb-fingerprint"}"#)
    );
    let plain = plan(&parse(BASE).expect("valid"), &data);
    assert!(ids(&runs).iter().all(|id| !ids(&plain).contains(id)));
    let no_angles = DatasetFacts {
        features: vec!["left_thigh_angle".into()],
        ..hugadb()
    };
    assert_eq!(
        spec.validate_test_against(&no_angles)
            .expect_err("feature missing")
            .to_string(),
        "experiments/x.yaml:8:17: test-dataset.path: feature `right_thigh_angle` is not in the test dataset (it has: left_thigh_angle)"
    );
}

/// `leave-one-user-out-subset` plans those runs of the full leave-one-user-out (same ids, in the
/// dataset's user order) that hold out a listed user; bad lists are named where they are.
#[test]
fn a_leave_one_user_out_subset_plans_runs_of_the_full_one() {
    let subset = "folds: { leave-one-user-out-subset: { test-users: [u04, u02] } }";
    let spec = parse(&edit("folds: leave-one-user-out", subset)).expect("valid");
    let data = synthetic();
    let runs = plan(&spec, &data);
    let full = plan(&parse(BASE).expect("valid"), &data);
    // 2 models × 2 seeds × 2 listed users.
    assert_eq!(runs.len(), 2 * 2 * 2);
    let held = |r: &RunPlan| match &r.fold {
        FoldSpec::LeaveOneUserOut { test_user } => test_user.clone(),
        other => panic!("not a leave-one-user-out fold: {other:?}"),
    };
    let expected: Vec<String> = full
        .iter()
        .filter(|r| ["u02", "u04"].contains(&held(r).as_str()))
        .map(|r| r.id.to_string())
        .collect();
    assert_eq!(ids(&runs), expected);
    assert_eq!(held(&runs[0]), "u02", "the dataset's order, not the list's");

    let e = error(&edit(
        "folds: leave-one-user-out",
        "folds: { leave-one-user-out-subset: { test-users: [] } }",
    ));
    assert!(
        e.starts_with("experiments/x.yaml:7:")
            && e.ends_with(
                "folds.leave-one-user-out-subset.test-users: test-users must list at least one user"
            ),
        "{e}"
    );
    let e = error(&edit(
        "folds: leave-one-user-out",
        "folds: { leave-one-user-out-subset: { test-users: [u01, u01] } }",
    ));
    assert!(
        e.ends_with("folds.leave-one-user-out-subset.test-users[1]: user `u01` is listed twice"),
        "{e}"
    );
    let unknown = parse(&edit(
        "folds: leave-one-user-out",
        "folds: { leave-one-user-out-subset: { test-users: [u01, u09] } }",
    ))
    .expect("valid without data");
    let e = unknown
        .validate_against(&data)
        .expect_err("u09 is unknown")
        .to_string();
    assert!(
        e.ends_with(
            "folds.leave-one-user-out-subset.test-users[1]: user `u09` is not in the dataset"
        ),
        "{e}"
    );
    // The self-labelling days choose their users with new-users, not folds.
    let days = days("", "").replace(
        "folds: leave-one-user-out",
        "folds: { leave-one-user-out-subset: { test-users: [u01] } }",
    );
    let e = error(&days);
    assert!(
        e.contains("folds: self-labelling-days makes each new user the test user in turn"),
        "{e}"
    );
}

#[test]
fn k_fold_plans_one_run_per_fold_index() {
    let spec = parse(&edit(
        "folds: leave-one-user-out",
        "folds: { k-fold: { k: 3, seed: 4 } }",
    ))
    .expect("valid");
    let runs = plan(&spec, &synthetic());
    assert_eq!(runs.len(), 2 * 2 * 3);
    assert_eq!(
        runs[0].fold,
        FoldSpec::KFold {
            k: 3,
            seed: 4,
            index: 0
        }
    );
    assert_eq!(
        error(&edit(
            "folds: leave-one-user-out",
            "folds: { k-fold: { k: 1, seed: 4 } }"
        )),
        "experiments/x.yaml:7:20: folds.k-fold.k: k must be >= 2, got 1"
    );
}

#[test]
fn fine_tuning_and_the_forest() {
    let yaml = format!("{BASE}{DAYS}").replace("delta: -10", "delta: 0\n    update: fine-tune");
    assert_eq!(
        error(&yaml),
        "experiments/x.yaml:26:5: protocol.self-labelling-days.update: model `rf` is a random-forest, which cannot be fine-tuned: use update: retrain"
    );
    let spec = parse(&days(
        "delta: -10",
        "delta: -5\n    update: fine-tune\n    fine-tune-epochs: 3\n    fine-tune-lr: 3.0e-4",
    ))
    .expect("valid");
    let runs = plan(&spec, &synthetic());
    assert!(
        runs[0]
            .config_text()
            .contains(r#""update":{"fine-tune":{"epochs":3,"lr":0.0003}}"#),
        "{}",
        runs[0].config_text()
    );
    assert!(runs.iter().all(|r| matches!(
        r.protocol,
        RunProtocol::SelfLabellingDays {
            update: Update::FineTune { epochs: 3, lr, .. },
            ..
        } if lr == 3e-4
    )));
    // The defaults: 5 epochs at 1e-4.
    let default = plan(
        &parse(&days("delta: -10", "delta: -5\n    update: fine-tune")).expect("valid"),
        &synthetic(),
    );
    assert!(
        default[0]
            .config_text()
            .contains(r#""update":{"fine-tune":{"epochs":5,"lr":0.0001}}"#)
    );
    // The fine-tune's epochs and learning rate are part of a run's identity; retraining's
    // runs are not touched by them.
    let id = |edit: &str| {
        let spec = parse(&days("delta: -10", &format!("delta: -5\n{edit}"))).expect("valid");
        ids(&plan(&spec, &synthetic()))
    };
    let base = id("    update: fine-tune\n    fine-tune-epochs: 3\n    fine-tune-lr: 3.0e-4");
    assert_eq!(
        base,
        id("    update: fine-tune\n    fine-tune-lr: 3.0e-4\n    fine-tune-epochs: 3")
    );
    assert_ne!(
        base,
        id("    update: fine-tune\n    fine-tune-epochs: 4\n    fine-tune-lr: 3.0e-4")
    );
    assert_ne!(
        base,
        id("    update: fine-tune\n    fine-tune-epochs: 3\n    fine-tune-lr: 1.0e-4")
    );
    let retrain = id("    update: retrain");
    assert_ne!(base, retrain);
    assert_eq!(
        retrain,
        id("    update: retrain\n    fine-tune-epochs: 9\n    fine-tune-lr: 1.0e-2")
    );
    // Impossible values, with their place in the file.
    assert_eq!(
        error(&days(
            "delta: -10",
            "delta: -5\n    update: fine-tune\n    fine-tune-epochs: 0"
        )),
        "experiments/x.yaml:24:5: protocol.self-labelling-days.fine-tune-epochs: fine-tune-epochs must be >= 1, got 0"
    );
    assert_eq!(
        error(&days(
            "delta: -10",
            "delta: -5\n    update: fine-tune\n    fine-tune-lr: 0"
        )),
        "experiments/x.yaml:24:5: protocol.self-labelling-days.fine-tune-lr: fine-tune-lr must be > 0, got 0"
    );
    assert_eq!(
        error(&days(
            "delta: -10",
            "delta: -5\n    update: fine-tune\n    fine-tune-lr: -1.0e-3"
        )),
        "experiments/x.yaml:24:5: protocol.self-labelling-days.fine-tune-lr: fine-tune-lr must be > 0, got -0.001"
    );
    assert_eq!(
        error(&days(
            "delta: -10",
            "delta: -5\n    update: fine-tune\n    fine-tune-lr: fast"
        )),
        "experiments/x.yaml:24:5: protocol.self-labelling-days.fine-tune-lr: invalid type: string \"fast\", expected a number"
    );
}

#[test]
fn missing_files_and_run_id_text() {
    let err = Spec::load(Path::new("/nonexistent/x.yaml")).expect_err("no file");
    assert!(matches!(err, SpecError::Io { .. }));
    assert!(
        err.to_string()
            .starts_with("cannot read /nonexistent/x.yaml: ")
    );
    let run = &plan(&parse(BASE).expect("valid"), &synthetic())[0];
    let text = run.id.to_string();
    assert_eq!(text.len(), 16);
    assert_eq!(
        text.parse::<gaitcast_spec::RunId>().expect("parses"),
        run.id
    );
    assert!("not-an-id".parse::<gaitcast_spec::RunId>().is_err());
}

#[test]
fn current_time_and_target_window_share_their_runs() {
    // Sec. V-A and V-B analyse the same leave-one-user-out models: the two experiments resolve
    // to the same configurations, so the runs are planned (and trained) once.
    for (a, b, data) in [
        ("paper-current-time", "paper-target-window", hugadb()),
        ("quick-current-time", "quick-target-window", synthetic()),
    ] {
        let a: BTreeSet<String> = ids(&plan(&load(a), &data)).into_iter().collect();
        let b: BTreeSet<String> = ids(&plan(&load(b), &data)).into_iter().collect();
        assert_eq!(a, b);
    }
}

#[test]
fn nested_and_mixed_parameters_pass_through_the_spec() {
    let yaml = edit(
        "    lr: 1.0e-3\n",
        "    lr: 1.0e-3\n    augment: { gain: 0.1 }\n",
    )
    .replace(
        "    trees: 10\n",
        "    trees: 10\n    max-features: 1\n    max-depth: 8\n",
    );
    let spec = parse(&yaml).expect("valid");
    let ModelSpec::Tcn(t) = &spec.models()[0].spec else {
        panic!("a tcn")
    };
    assert_eq!(t.training.augment.gain, 0.1);
    let ModelSpec::RandomForest(f) = &spec.models()[1].spec else {
        panic!("a forest")
    };
    assert_eq!(f.max_features, gaitcast_spec::MaxFeatures::Count(1));
    assert_eq!(f.max_depth, Some(8));
    // Sweeping a nested parameter.
    let spec = parse(&format!(
        "{BASE}sweep:\n  grid:\n    tcn.augment.offset-deg: [0, 2.5]\n"
    ))
    .expect("valid");
    let offsets: Vec<String> = tcn_variants(&spec)
        .iter()
        .map(|v| v.sweep["tcn.augment.offset-deg"].to_string())
        .collect();
    assert_eq!(offsets, ["0.0", "2.5"]);
}

#[test]
fn the_schema_in_the_experiments_readme_is_valid() {
    let readme = std::fs::read_to_string(experiments_dir().join("README.md")).expect("README");
    let start = readme.find("```yaml\n").expect("a yaml block") + "```yaml\n".len();
    let end = start + readme[start..].find("```").expect("its end");
    let spec =
        Spec::parse(&readme[start..end], "experiments/README.md").unwrap_or_else(|e| panic!("{e}"));
    // 2 × 2 grid points × 8 random samples for the TCN, one Transformer, one forest.
    assert_eq!(spec.variants().len(), 2 * 2 * 8 + 2);
}

// ---- the validation rule and min-epochs -----------------------------------------------------

fn tcn_of(spec: &Spec) -> gaitcast_spec::Training {
    spec.models()
        .iter()
        .find_map(|v| match &v.spec {
            ModelSpec::Tcn(t) => Some(t.training.clone()),
            _ => None,
        })
        .expect("a tcn")
}

#[test]
fn validation_rules_parse_and_name_their_identity() {
    use gaitcast_spec::Validation;
    let with = |line: &str| edit("    lr: 1.0e-3\n", &format!("    lr: 1.0e-3\n{line}\n"));
    let share = parse(&with("    validation: { share: 0.2 }\n    min-epochs: 6")).expect("valid");
    let t = tcn_of(&share);
    assert_eq!(t.validation, Validation::Share(0.2));
    assert_eq!(t.min_epochs, 6);
    assert!(t.validation.loss_per_user());
    let text = plan(&share, &synthetic())[0].config_text();
    assert!(text.contains(r#""validation":{"share":0.2}"#), "{text}");
    assert!(text.contains(r#""min-epochs":6"#), "{text}");
    assert!(!text.contains("val-users"), "{text}");
    // The older key and the new one say the same and give the same runs.
    let old = parse(&with("    val-users: 2")).expect("valid");
    let new = parse(&with("    validation: { users: 2 }")).expect("valid");
    assert_eq!(tcn_of(&old).validation, Validation::Users(2));
    assert_eq!(
        ids(&plan(&old, &synthetic())),
        ids(&plan(&new, &synthetic()))
    );
    // The default keeps the identity it had before the key existed.
    let base = plan(&parse(BASE).expect("valid"), &synthetic());
    let one = parse(&with("    validation: { users: 1 }")).expect("valid");
    assert_eq!(ids(&base), ids(&plan(&one, &synthetic())));
    let none = parse(&with("    validation: none")).expect("valid");
    assert_eq!(tcn_of(&none).validation, Validation::None);
    let zero = parse(&with("    val-users: 0")).expect("valid");
    assert_eq!(
        ids(&plan(&none, &synthetic())),
        ids(&plan(&zero, &synthetic()))
    );
    // Each rule is its own computation (the forest's runs are shared).
    let tcn_ids = |runs: Vec<RunPlan>| -> Vec<String> {
        runs.iter()
            .filter(|r| r.model == "tcn")
            .map(|r| r.id.to_string())
            .collect()
    };
    let base_tcn = tcn_ids(base);
    assert!(
        tcn_ids(plan(&share, &synthetic()))
            .iter()
            .all(|i| !base_tcn.contains(i))
    );
}

#[test]
fn bad_validation_rules_are_located() {
    let with = |line: &str| edit("    lr: 1.0e-3\n", &format!("    lr: 1.0e-3\n{line}\n"));
    let e = error(&with("    validation: { share: 1.5 }"));
    assert!(
        e.contains("models.tcn.validation.share: validation.share must be in (0, 1), got 1.5"),
        "{e}"
    );
    assert!(e.starts_with("experiments/x.yaml:16:"), "{e}");
    let e = error(&with("    validation: { folds: 2 }"));
    assert!(
        e.contains("models.tcn.validation: expected `none`, `{ users: N }` or `{ share: S }`"),
        "{e}"
    );
    let e = error(&with("    validation: all"));
    assert!(e.contains("got `all`"), "{e}");
    let e = error(&with("    validation: none\n    val-users: 1"));
    assert!(
        e.contains("give `validation` or the older `val-users`, not both"),
        "{e}"
    );
    let e = error(&with("    epochs: 3\n    min-epochs: 4"));
    assert!(
        e.contains("models.tcn.min-epochs: min-epochs = 4 exceeds epochs = 3"),
        "{e}"
    );
    let e = error(&with("    min-epochs: 0"));
    assert!(e.contains("min-epochs must be >= 1, got 0"), "{e}");
}

#[test]
fn an_explicit_split_may_leave_test_empty_only_with_a_test_dataset() {
    let explicit = "folds: { explicit: { train: [u01, u02, u03], test: [] } }\n";
    let e = error(&edit("folds: leave-one-user-out\n", explicit));
    assert!(e.contains("folds.explicit.test: test must list at least one user (or the spec names a test-dataset)"), "{e}");
    let yaml = edit(
        "folds: leave-one-user-out\n",
        &format!("{explicit}test-dataset: {{ path: data/hugadb-v1 }}\n"),
    );
    let spec = parse(&yaml).expect("valid: train on all of A, test on B");
    let data = synthetic();
    let test = hugadb();
    let runs = spec
        .plan(&PlanContext {
            test_data: Some(&test),
            ..PlanContext::new(&data, "v")
        })
        .expect("plans");
    assert_eq!(runs.len(), 2 * 2, "one explicit fold × 2 models × 2 seeds");
    assert!(
        runs.iter()
            .all(|r| matches!(&r.fold, FoldSpec::Explicit { test, .. } if test.is_empty()))
    );
}

#[test]
fn resources_are_checked_and_never_part_of_a_run_id() {
    let base = "name: r\ndataset: { path: data/synthetic, features: [left_thigh_angle, right_thigh_angle] }\n\
                seeds: [0]\nmodels:\n  rf: { arch: random-forest, trees: 4 }\n";
    let with = format!("{base}resources:\n  rf: {{ cpus: 2, mem-mb: 512 }}\n");
    let dir = tempfile::tempdir().expect("tempdir");
    let load = |name: &str, text: &str| {
        let path = dir.path().join(format!("{name}.yaml"));
        std::fs::write(&path, text.replace("name: r", &format!("name: {name}"))).expect("write");
        Spec::load(&path)
    };
    let plain = load("plain", base).expect("plain");
    let asked = load("asked", &with).expect("with resources");
    let r = asked.resources("rf").expect("rf's resources");
    assert_eq!((r.cpus, r.mem_mb, r.time_min), (Some(2), Some(512), None));
    assert!(plain.resources("rf").is_none());
    let data = synthetic();
    let ids = |s: &Spec| -> Vec<String> {
        s.plan(&PlanContext::new(&data, "v"))
            .expect("plan")
            .into_iter()
            .map(|r| r.id.to_string())
            .collect()
    };
    assert_eq!(
        ids(&plain),
        ids(&asked),
        "resources are an execution choice"
    );
    let e = load("bad", &format!("{base}resources:\n  tcn: {{ cpus: 0 }}\n"))
        .expect_err("unknown model and a zero count")
        .to_string();
    assert!(
        e.contains("resources.tcn") && e.contains("not a model"),
        "{e}"
    );
    assert!(e.contains("cpus must be >= 1, got 0"), "{e}");
}

#[test]
fn declared_days_tests_name_the_protocols_arms_and_days() {
    let tests = "days-tests:\n  improves:\n    - { arm: self-label, from: 0, to: 2 }\n  versus:\n    - { arm: self-label, against: ground-truth, days: [1, 2], margin: 0.01 }\n";
    let spec = parse(&format!("{}{tests}", days("", ""))).expect("valid");
    let t = spec.days_tests().expect("declared");
    assert_eq!(t.alpha, 0.05);
    assert_eq!(t.improves.len(), 1);
    assert_eq!((t.improves[0].from, t.improves[0].to), (0, 2));
    // A day the protocol does not have, an arm it does not run, a margin of zero: each said
    // where it is written.
    let bad = tests
        .replace("to: 2", "to: 3")
        .replace("against: ground-truth", "against: self-label-walking")
        .replace("margin: 0.01", "margin: 0");
    let err = error(&format!("{}{bad}", days("", "")));
    for want in [
        "days-tests.improves[0].to: day 3 is not a day of the protocol (0..3)",
        "days-tests.versus[0].against: arm `self-label-walking` is not among the protocol's arms",
        "days-tests.versus[0].margin: margin must be positive, got 0",
    ] {
        assert!(err.contains(want), "missing {want:?} in\n{err}");
    }
    // Cross-validation has compare: for that.
    let cv = format!("{BASE}{tests}");
    assert!(error(&cv).contains("days-tests is for the self-labelling days"));
}

/// The stair-pairs rule pairs the i-th ascent recording with the i-th descent one (id order),
/// keeps pairs that hold level walking, and leaves out a user with fewer pairs than days.
#[test]
fn stair_pairs_group_ascent_with_descent_recordings() {
    use gaitcast_spec::DayGroups;
    let seq = |id: &str, classes: &[(&str, usize)]| SequenceFacts {
        id: id.into(),
        user: "u".into(),
        class_samples: classes.iter().map(|(c, n)| (c.to_string(), *n)).collect(),
    };
    let seqs = [
        seq("u_03", &[("LG", 100), ("SD", 50)]),
        seq("u_01", &[("LG", 100), ("SA", 50)]),
        seq("u_02", &[("SA", 50)]),
        seq("u_04", &[("SD", 50)]),
        seq("u_05", &[("LG", 10), ("SA", 40)]),
    ];
    let refs: Vec<&SequenceFacts> = seqs.iter().collect();
    let groups = DayGroups::StairPairs.of(&refs, 3, 2);
    // Ascent u_01, u_02, u_05; descent u_03, u_04: (u_01, u_03) holds LG, (u_02, u_04) holds
    // none (stairs only, dropped); u_05 has no descent partner left.
    assert_eq!(groups, vec![vec!["u_01".to_string(), "u_03".to_string()]]);
    let consecutive = DayGroups::Consecutive.of(&refs, 2, 2);
    assert_eq!(
        consecutive,
        vec![
            vec!["u_01".to_string(), "u_02".to_string()],
            vec!["u_03".to_string(), "u_04".to_string()]
        ]
    );
}

#[test]
fn select_candidates_are_checked_like_models_and_change_the_run_identity() {
    let with = |select: &str| format!("{BASE}select:\n{select}");
    let ok = parse(&with(
        "  inner-folds: 3\n  candidates:\n    rf: [ {}, { trees: 20, min-samples-leaf: 2 } ]\n",
    ))
    .expect("valid");
    let s = ok.selection("rf").expect("rf is selected");
    assert_eq!((s.inner_folds, s.seed, s.candidates.len()), (3, 0, 2));
    assert!(ok.selection("tcn").is_none());
    // The candidates are part of the selected model's run ids, not of the others'.
    let plain = parse(BASE).expect("base");
    let data = synthetic();
    let ctx = PlanContext::new(&data, "v");
    let ids = |spec: &Spec, model: &str| -> BTreeSet<String> {
        spec.plan(&ctx)
            .expect("plans")
            .into_iter()
            .filter(|r| r.model == model)
            .map(|r| r.id.to_string())
            .collect()
    };
    assert!(ids(&ok, "rf").is_disjoint(&ids(&plain, "rf")));
    assert_eq!(ids(&ok, "tcn"), ids(&plain, "tcn"));

    for (select, says) in [
        (
            "  candidates:\n    rf: [ { arch: tcn } ]\n",
            "select.candidates.rf[0].arch: a candidate keeps its model's architecture",
        ),
        (
            "  candidates:\n    rf: [ { trees: 0 } ]\n",
            "select.candidates.rf[0].trees",
        ),
        (
            "  candidates:\n    forest: [ {} ]\n",
            "select names \"forest\", which is not a model of this spec",
        ),
        (
            "  inner-folds: 1\n  candidates:\n    rf: [ {} ]\n",
            "inner-folds must be >= 2, got 1",
        ),
        (
            "  candidates:\n    rf: [ {}, { trees: 10 } ]\n",
            "the same recipe as an earlier one",
        ),
    ] {
        let e = error(&with(select));
        assert!(e.contains(says), "{select}: {e}");
    }
}
