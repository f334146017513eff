use super::*;
use serde_json::json;

fn run(id: &str, model: &str, params: Json) -> RunRow {
    RunRow {
        run_id: id.into(),
        experiment: "e".into(),
        model: model.into(),
        arch: String::new(),
        fold: None,
        user: None,
        seed: Some(0),
        status: "done".into(),
        dataset: "data/x".into(),
        fingerprint: "f".into(),
        code_version: "c".into(),
        params: flatten(&params),
    }
}

#[test]
fn configs_flatten_to_dotted_leaves() {
    let flat =
        flatten(&json!({"model": {"lr": 0.1, "channels": [8, 8], "name": "tcn"}, "seed": 3}));
    let keys: Vec<&str> = flat.keys().map(String::as_str).collect();
    assert_eq!(keys, ["model.channels", "model.lr", "model.name", "seed"]);
    assert_eq!(flat["model.channels"], json!([8, 8]));
}

#[test]
fn runs_group_by_model_and_swept_values() {
    let keys = vec!["rf.trees".to_owned(), "tcn.lr".to_owned()];
    let runs = vec![
        run(
            "a",
            "rf",
            json!({"model": {"trees": 2, "name": "rf"}, "seed": 0}),
        ),
        run(
            "b",
            "rf",
            json!({"model": {"trees": 4, "name": "rf"}, "seed": 0}),
        ),
        run(
            "c",
            "rf",
            json!({"model": {"trees": 2, "name": "rf"}, "seed": 1}),
        ),
        run("d", "tcn", json!({"model": {"lr": 0.01, "name": "tcn"}})),
    ];
    let groups = group_runs(runs, &keys);
    let got: Vec<(String, usize)> = groups
        .iter()
        .map(|g| (variant_name(&g.model, &g.values), g.runs.len()))
        .collect();
    assert_eq!(
        got,
        [
            ("rf[trees=2]".to_owned(), 2),
            ("rf[trees=4]".to_owned(), 1),
            ("tcn[lr=0.01]".to_owned(), 1)
        ]
    );
}

#[test]
fn parameter_rows_keep_only_keys_that_differ_between_columns() {
    let a = [
        run("a1", "tcn", json!({"model": {"lr": 0.1}, "seed": 0})),
        run("a2", "tcn", json!({"model": {"lr": 0.1}, "seed": 1})),
    ];
    let b = [
        run("b1", "tcn", json!({"model": {"lr": 0.2}, "seed": 0})),
        run(
            "b2",
            "tcn",
            json!({"model": {"lr": 0.2}, "seed": 1, "extra": true}),
        ),
    ];
    let rows = param_rows(&[&a, &b]);
    let got: Vec<(&str, Vec<Option<String>>)> = rows
        .iter()
        .map(|r| (r.key.as_str(), r.values.clone()))
        .collect();
    assert_eq!(
        got,
        [
            ("extra", vec![None, Some("true".to_owned())]),
            (
                "model.lr",
                vec![Some("0.1".to_owned()), Some("0.2".to_owned())]
            ),
        ]
    );
}

#[test]
fn slugs_are_safe_folder_names() {
    let refs = [
        "tiny".to_owned(),
        "sweep:rf".to_owned(),
        "../x y".to_owned(),
    ];
    assert_eq!(compare_slug(&refs), "compare-tiny-vs-sweep-rf-vs-..-x-y");
    assert!(!compare_slug(&refs).contains('/'));
}
