use super::*;

const SPEC: &str = "\
name: t
dataset: {path: data/synthetic-v1, features: [left_thigh_angle]}
window: {target-half: 2}
folds: leave-one-user-out
seeds: [0]
models:
  rf: {arch: random-forest, trees: 2, window: 4}
  tcn: {arch: tcn, channels: [4], kernel: 3, dilations: [1], epochs: 1}
  wide: {arch: tcn, channels: [8], kernel: 3, dilations: [1], epochs: 1}
protocol: cross-validation
compare:
  - { model: tcn, against: rf, alternative: greater }
  - { model: wide, against: tcn, alternative: two-sided, metric: auroc, offset: 1 }
";

#[test]
fn a_row_reads_its_columns_and_null_is_none() {
    let values = [
        Value::Text("tcn".into()),
        Value::Int(7),
        Value::Float(0.25),
        Value::Null,
        Value::Float(12.0),
        Value::Int(-3),
        Value::Text("[0.9, 0.8, x]".into()),
    ];
    let r = Row(&values);
    assert_eq!(r.text(0).as_deref(), Some("tcn"));
    assert_eq!(
        (r.int(1), r.seed(1), r.float(1)),
        (Some(7), Some(7), Some(7.0))
    );
    assert_eq!((r.float(2), r.int(2), r.text(2)), (Some(0.25), None, None));
    assert_eq!(
        (r.text(3), r.int(3), r.float(3), r.count(3)),
        (None, None, None, None)
    );
    // A count widened to a float (DuckDB's `sum`) reads as an integer; never negative.
    assert_eq!((r.count(4), r.count(5)), (Some(12), Some(0)));
    assert_eq!(r.floats(6), [0.9, 0.8]);
    // A column past the row's end reads as NULL rather than panicking.
    assert_eq!(r.text(99), None);
}

#[test]
fn declared_comparisons_come_from_the_stored_spec() {
    let (declared, note) = declared_comparisons("t", Some(SPEC), &[]);
    assert_eq!(note, None);
    let got: Vec<_> = declared
        .iter()
        .map(|c| {
            (
                c.model.as_str(),
                c.against.as_str(),
                c.alternative,
                c.metric.as_str(),
                c.offset,
            )
        })
        .collect();
    use gaitcast_eval::Alternative::{Greater, TwoSided};
    assert_eq!(
        got,
        [
            ("tcn", "rf", Greater, "auroc", 0),
            ("wide", "tcn", TwoSided, "auroc", 1)
        ]
    );
    // Without spec text, or with one this code cannot parse, every test is exploratory and
    // the page says why.
    for (yaml, says) in [
        (None, "no spec text"),
        (Some("  "), "no spec text"),
        (Some("name: [unclosed"), "does not parse"),
    ] {
        let (declared, note) = declared_comparisons("t", yaml, &[]);
        assert!(declared.is_empty());
        let note = note.expect("a note");
        assert!(
            note.contains(says) && note.contains("exploratory"),
            "{note}"
        );
    }
}

#[test]
fn the_index_headline_averages_each_users_seeds_first() {
    let score = |model: &str, user: &str, seed, auroc| UserScore {
        model: model.into(),
        user: user.into(),
        seed: Some(seed),
        auroc,
    };
    let run = |model: &str, status: &str| RunInfo {
        model: model.into(),
        status: status.into(),
        ..Default::default()
    };
    let data = ExperimentData {
        name: "exp".into(),
        runs: vec![run("tcn", "done"), run("rf", "failed"), run("tcn", "done")],
        // u1's three seeds count once: (0.9 + 0.7) / 2, not (0.9·3 + 0.7) / 4.
        user_auroc: vec![
            score("tcn", "u1", 0, 0.9),
            score("tcn", "u1", 1, 0.9),
            score("tcn", "u1", 2, 0.9),
            score("tcn", "u2", 0, 0.7),
            score("rf", "u1", 0, f64::NAN),
            score("rf", "u2", 0, 0.6),
        ],
        ..Default::default()
    };
    let entry = index_entry(&data);
    assert_eq!(entry.href, "exp/index.html");
    assert_eq!(entry.models, ["rf", "tcn"]);
    assert_eq!((entry.n_runs, entry.n_failed), (3, 1));
    assert_eq!(
        entry.headline.as_deref(),
        Some("rf 0.600, tcn 0.800 (mean AUROC at k)")
    );
    assert_eq!(index_entry(&ExperimentData::default()).headline, None);
}

#[test]
fn rows_skip_a_row_missing_a_required_value() {
    let dir = tempfile::tempdir().expect("temp dir");
    let reg = Registry::open(dir.path()).expect("registry");
    let got = rows(
        &reg,
        "SELECT * FROM (VALUES ('a', 1), (NULL, 2), ('c', NULL)) AS t(name, n) ORDER BY 1",
        &[],
        |r| Some((r.text(0)?, r.int(1))),
    )
    .expect("query");
    assert_eq!(got, [("a".to_owned(), Some(1)), ("c".to_owned(), None)]);
}

#[test]
fn names_reach_the_sql_as_parameters() {
    let dir = tempfile::tempdir().expect("temp dir");
    let reg = Registry::open(dir.path()).expect("registry");
    // A quote in a name is data, not SQL; the VALUES list of the suit query binds the same way.
    let sql = format!(
        "SELECT name, n FROM (VALUES {}) AS t(name, n) WHERE name <> ? ORDER BY name",
        ["(?, ?)"; 2].join(", ")
    );
    let got = rows(&reg, &sql, &["o'brien", "1", "x", "2", "x"], |r| {
        Some((r.text(0)?, r.text(1)?))
    })
    .expect("query");
    assert_eq!(got, [("o'brien".to_owned(), "1".to_owned())]);
    let own = rows(
        &reg,
        &format!("SELECT count(*) FROM (VALUES ('d''s'), (NULL), ('e')) AS t(dataset) WHERE {OWN}"),
        &["d's"],
        |r| r.int(0),
    )
    .expect("query");
    assert_eq!(own, [2], "the dataset's rows and those without one");
}
