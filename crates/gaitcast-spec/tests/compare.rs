//! The experiment-level `compare:` key: parsing with its defaults, every error with its located
//! message, its absence from run identity, and the committed experiments' declarations.

use gaitcast_spec::{Alternative, CompareMetric, Comparison, DatasetFacts, PlanContext, Spec};

const FILE: &str = "experiments/x.yaml";

/// A valid spec with known line numbers; `compare:` starts on line 23.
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
  transformer:
    arch: transformer
    d-model: 16
    heads: 2
  rf:
    arch: random-forest
    trees: 10
store-predictions:
  offsets: [-10, 0]
  sequences: first
";

fn with_compare(entries: &str) -> String {
    format!("{BASE}compare:\n{entries}")
}

fn error(yaml: &str) -> String {
    match Spec::parse(yaml, FILE) {
        Ok(_) => panic!("expected an error for:\n{yaml}"),
        Err(e) => e.to_string(),
    }
}

fn facts() -> DatasetFacts {
    let users: Vec<String> = (1..=5).map(|i| format!("u{i:02}")).collect();
    DatasetFacts {
        fingerprint: "f".into(),
        features: vec!["left_thigh_angle".into(), "right_thigh_angle".into()],
        sequences_per_user: users.iter().map(|u| (u.clone(), 6)).collect(),
        sequences: gaitcast_spec::SequenceFacts::numbered(&users, 6),
        users,
        min_sequence_len: 2000,
    }
}

#[test]
fn comparisons_parse_with_their_defaults_in_file_order() {
    let spec = Spec::parse(
        &with_compare(
            "  - { model: tcn, against: rf, alternative: greater }\n\
             \x20 - { model: transformer, against: tcn, alternative: two-sided, offset: -10 }\n\
             \x20 - { model: rf, against: transformer, alternative: less, metric: accuracy }\n",
        ),
        FILE,
    )
    .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        spec.comparisons(),
        [
            Comparison {
                model: "tcn".into(),
                against: "rf".into(),
                alternative: Alternative::Greater,
                offset: 0,
                metric: CompareMetric::Auroc,
            },
            Comparison {
                model: "transformer".into(),
                against: "tcn".into(),
                alternative: Alternative::TwoSided,
                offset: -10,
                metric: CompareMetric::Auroc,
            },
            Comparison {
                model: "rf".into(),
                against: "transformer".into(),
                alternative: Alternative::Less,
                offset: 0,
                metric: CompareMetric::Accuracy,
            },
        ]
    );
    assert_eq!(spec.comparisons()[1].alternative.name(), "two-sided");
    assert_eq!(spec.comparisons()[2].metric.name(), "accuracy");
    let none = Spec::parse(BASE, FILE).expect("valid");
    assert!(none.comparisons().is_empty());
}

#[test]
fn comparisons_are_not_part_of_any_run_id() {
    let facts = facts();
    let ctx = PlanContext::new(&facts, "gaitcast 0.1.0");
    let plain = Spec::parse(BASE, FILE)
        .expect("valid")
        .plan(&ctx)
        .expect("plans");
    let declared = Spec::parse(
        &with_compare("  - { model: tcn, against: rf, alternative: greater }\n"),
        FILE,
    )
    .expect("valid")
    .plan(&ctx)
    .expect("plans");
    let ids = |runs: &[gaitcast_spec::RunPlan]| -> Vec<String> {
        runs.iter().map(|r| r.id.to_string()).collect()
    };
    assert_eq!(plain.len(), 3 * 2 * 5);
    assert_eq!(ids(&plain), ids(&declared));
}

#[test]
fn unknown_models_are_located_at_their_field() {
    assert_eq!(
        error(&with_compare(
            "  - { model: tcn, against: lstm, alternative: greater }\n"
        )),
        "experiments/x.yaml:24:19: compare[0].against: no model named `lstm` (models: tcn, transformer, rf)"
    );
    assert_eq!(
        error(&with_compare(
            "  - model: gru\n    against: rf\n    alternative: greater\n"
        )),
        "experiments/x.yaml:24:5: compare[0].model: no model named `gru` (models: tcn, transformer, rf)"
    );
}

#[test]
fn a_model_is_not_compared_against_itself_nor_twice() {
    assert_eq!(
        error(&with_compare(
            "  - { model: tcn, against: tcn, alternative: greater }\n"
        )),
        "experiments/x.yaml:24:19: compare[0].against: model `tcn` cannot be compared against itself"
    );
    let e = error(&with_compare(
        "  - { model: tcn, against: rf, alternative: greater }\n\
         \x20 - { model: rf, against: tcn, alternative: less }\n",
    ));
    assert_eq!(
        e,
        "experiments/x.yaml:25:5: compare[1]: `rf` against `tcn` (auroc at offset 0) is already declared in compare[0]"
    );
    // The same pair at another offset is another hypothesis.
    Spec::parse(
        &with_compare(
            "  - { model: tcn, against: transformer, alternative: greater }\n\
             \x20 - { model: tcn, against: transformer, alternative: greater, offset: -10 }\n",
        ),
        FILE,
    )
    .unwrap_or_else(|e| panic!("{e}"));
}

#[test]
fn alternatives_metrics_and_keys_are_checked_by_type() {
    let e = error(&with_compare(
        "  - { model: tcn, against: rf, alternative: bigger }\n",
    ));
    assert!(
        e.starts_with("experiments/x.yaml:24:32: compare[0].alternative: unknown variant `bigger`"),
        "{e}"
    );
    assert!(e.contains("`greater`, `less`, `two-sided`"), "{e}");
    let e = error(&with_compare(
        "  - { model: tcn, against: rf, alternative: greater, metric: f1 }\n",
    ));
    assert!(
        e.starts_with("experiments/x.yaml:24:54: compare[0].metric: unknown variant `f1`"),
        "{e}"
    );
    let e = error(&with_compare(
        "  - { model: tcn, against: rf, alternative: greater, level: 0.9 }\n",
    ));
    assert!(
        e.contains("compare[0]") && e.contains("unknown field `level`"),
        "{e}"
    );
    let e = error(&with_compare("  - { model: tcn, against: rf }\n"));
    assert!(
        e.contains("compare[0]") && e.contains("missing field `alternative`"),
        "{e}"
    );
}

#[test]
fn offsets_must_exist_for_both_models() {
    assert_eq!(
        error(&with_compare(
            "  - { model: tcn, against: transformer, alternative: greater, offset: 61 }\n"
        )),
        "experiments/x.yaml:24:63: compare[0].offset: offset 61 is outside the target window [-60, 60]"
    );
    assert_eq!(
        error(&with_compare(
            "  - { model: tcn, against: rf, alternative: greater, offset: -10 }\n"
        )),
        "experiments/x.yaml:24:54: compare[0].offset: model `rf` is a random-forest, which estimates only offset 0, not -10"
    );
    assert_eq!(
        error(&with_compare(
            "  - { model: tcn, against: transformer, alternative: greater, offset: 5, metric: accuracy }\n"
        )),
        "experiments/x.yaml:24:74: compare[0].metric: accuracy is computed at offset 0 and the store-predictions offsets only, not at 5"
    );
    // −10 is a stored offset, so its accuracy exists.
    Spec::parse(
        &with_compare(
            "  - { model: tcn, against: transformer, alternative: greater, offset: -10, metric: accuracy }\n",
        ),
        FILE,
    )
    .unwrap_or_else(|e| panic!("{e}"));
}

#[test]
fn self_labelling_days_declare_no_comparisons() {
    let yaml = format!(
        "{}protocol:\n  self-labelling-days: {{ days: 2, orderings: 1 }}\ncompare:\n  - {{ model: tcn, against: transformer, alternative: greater }}\n",
        BASE.replace("  rf:\n    arch: random-forest\n    trees: 10\n", "")
    );
    assert_eq!(
        error(&yaml),
        "experiments/x.yaml:22:1: compare: compare is for cross-validation: the self-labelling days are compared per arm and day"
    );
}

fn experiment(name: &str) -> Spec {
    let dir = std::path::PathBuf::from(
        std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_else(|| env!("CARGO_MANIFEST_DIR").into()),
    )
    .join("../../experiments");
    Spec::load(&dir.join(format!("{name}.yaml"))).unwrap_or_else(|e| panic!("{e}"))
}

fn declared(spec: &Spec) -> Vec<(String, String, &'static str)> {
    spec.comparisons()
        .iter()
        .map(|c| (c.model.clone(), c.against.clone(), c.alternative.name()))
        .collect()
}

#[test]
fn committed_experiments_declare_their_comparisons() {
    let tcn_rf = ("tcn".to_owned(), "rf".to_owned(), "greater");
    let tf_rf = ("transformer".to_owned(), "rf".to_owned(), "greater");
    for name in ["hugadb-current-time", "hugadb-current-time-short"] {
        assert_eq!(
            declared(&experiment(name)),
            std::slice::from_ref(&tcn_rf),
            "{name}"
        );
    }
    for name in [
        "paper-current-time",
        "paper-target-window",
        "quick-current-time",
        "quick-target-window",
    ] {
        let spec = experiment(name);
        assert_eq!(declared(&spec), [tcn_rf.clone(), tf_rf.clone()], "{name}");
        assert!(
            spec.comparisons()
                .iter()
                .all(|c| c.offset == 0 && c.metric == CompareMetric::Auroc)
        );
    }
}
