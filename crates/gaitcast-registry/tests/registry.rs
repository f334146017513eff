//! The registry against a real DuckDB file in a temporary folder, over real Parquet files the
//! tests write through the contract's writer (`gaitcast_registry::rows`), laid out as the runner
//! lays them out.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use gaitcast_registry::rows::{
    self, ConfusionRow, DayRow, FitRow, Kind, MetricRow, OwnedCell, PredictionRow, PseudoLabelRow,
    Row, SuitKey, SuitStepRow, SuitSwitchRow, TrainLogRow,
};
use gaitcast_registry::{
    Access, NewDeployment, QueryResult, Registry, RegistryError, RunStatus, Value,
};

/// One fake run: identity, and its macro AUROC per (user, offset).
struct FakeRun {
    id: &'static str,
    model: &'static str,
    arch: &'static str,
    fold: u32,
    seed: u64,
    status: RunStatus,
    error: Option<&'static str>,
    lr: f64,
    auroc: Vec<(&'static str, i32, f64)>,
}

impl FakeRun {
    fn done(
        id: &'static str,
        model: &'static str,
        arch: &'static str,
        fold: u32,
        auroc: Vec<(&'static str, i32, f64)>,
    ) -> Self {
        Self {
            id,
            model,
            arch,
            fold,
            seed: 7,
            status: RunStatus::Done,
            error: None,
            lr: 1e-3,
            auroc,
        }
    }

    fn run_json(&self) -> String {
        serde_json::json!({
            "run_id": self.id,
            "experiment": "paper-loso",
            "model": self.model,
            "arch": self.arch,
            "protocol": "cross-validation",
            "fold": self.fold,
            "user": format!("u{:02}", self.fold),
            "seed": self.seed,
            "arm": null,
            "day": null,
            "params": { "lr": self.lr, "channels": [16, 32, 64], "opt": { "name": "adam" } },
            "dataset": "data/synthetic",
            "dataset_fingerprint": "fp-123",
            "code_version": "0.1.0+test",
            "status": self.status.as_str(),
            "error": self.error,
            "started_at": "2024-05-01T12:00:00+02:00",
            "finished_at": "2024-05-01T10:05:30.5Z",
            "wall_s": 330.5
        })
        .to_string()
    }
}

/// Writes a run as the runner does: into `.tmp-<id>-<pid>`, renamed into place at the end.
fn write_run(root: &Path, run: &FakeRun) -> PathBuf {
    let runs = root.join("runs");
    let tmp = runs.join(format!(".tmp-{}-{}", run.id, std::process::id()));
    std::fs::create_dir_all(&tmp).expect("create the temporary run folder");
    std::fs::write(tmp.join("run.json"), run.run_json()).expect("write run.json");
    if run.status == RunStatus::Done {
        write_files(&tmp, run);
    }
    let dir = runs.join(run.id);
    std::fs::rename(&tmp, &dir).expect("rename the run into place");
    dir
}

/// The run's Parquet files, written through the contract's writer as the runner writes them.
fn write_files(dir: &Path, run: &FakeRun) {
    let metrics: Vec<MetricRow> = run
        .auroc
        .iter()
        .map(|&(user, offset, value)| MetricRow {
            dataset: "hugadb".into(),
            user: user.into(),
            offset,
            metric: "auroc".into(),
            class: "macro".into(),
            value: Some(value),
            n: 300,
            n_classes: Some(3),
        })
        .collect();
    let user = run.auroc[0].0;
    let predictions: Vec<PredictionRow> = [(0, [0.1, 0.8, 0.1], 1), (1, [0.7, 0.2, 0.1], 0)]
        .into_iter()
        .map(|(t, p, label)| PredictionRow {
            dataset: "hugadb".into(),
            user: user.into(),
            sequence: "s1".into(),
            t,
            offset: 0,
            p,
            label,
        })
        .collect();
    let confusion: Vec<ConfusionRow> = [("LG", "LG", 40), ("SA", "LG", 2)]
        .into_iter()
        .map(|(truth, predicted, count)| ConfusionRow {
            dataset: "hugadb".into(),
            user: user.into(),
            offset: 0,
            truth: truth.into(),
            predicted: predicted.into(),
            count,
        })
        .collect();
    let train_log: Vec<TrainLogRow> = [(0, 1.0, 1.1, 0.7, 2.0), (1, 0.5, 0.6, 0.8, 2.5)]
        .into_iter()
        .map(
            |(epoch, train_loss, val_loss, val_auroc, seconds)| TrainLogRow {
                epoch,
                train_loss,
                val_loss: Some(val_loss),
                val_auroc: Some(val_auroc),
                seconds,
            },
        )
        .collect();
    let identity = [run.id, "paper-loso", run.model];
    let write = |file: &str, result: Result<(), rows::RowsError>| {
        result.unwrap_or_else(|e| panic!("write {file}: {e}"));
    };
    let path = |kind: &Kind| dir.join(kind.file_name());
    write(
        "metrics",
        rows::write_file(&path(&rows::METRICS), &identity, &metrics),
    );
    write(
        "predictions",
        rows::write_file(&path(&rows::PREDICTIONS), &identity[..1], &predictions),
    );
    write(
        "confusion",
        rows::write_file(&path(&rows::CONFUSION), &identity[..1], &confusion),
    );
    write(
        "train_log",
        rows::write_file(&path(&rows::TRAIN_LOG), &identity[..1], &train_log),
    );
    std::fs::create_dir_all(dir.join("model")).expect("create the model folder");
    std::fs::write(dir.join("model").join("weights.bin"), b"w").expect("write a model file");
}

fn tcn_run() -> FakeRun {
    FakeRun::done(
        "run-tcn-1",
        "tcn",
        "tcn",
        1,
        vec![("u01", -10, 0.95), ("u01", 0, 0.90), ("u02", 0, 0.80)],
    )
}

fn rf_run() -> FakeRun {
    FakeRun::done(
        "run-rf-1",
        "rf",
        "random-forest",
        1,
        vec![("u01", -10, 0.75), ("u01", 0, 0.70), ("u02", 0, 0.60)],
    )
}

const MEAN_AUROC: &str = r#"SELECT model, avg(value) AS auroc FROM run_metrics
    WHERE metric = 'auroc' AND class = 'macro' AND "offset" = 0 GROUP BY model ORDER BY model"#;

/// The queries a rebuild must answer identically.
const PROBES: [&str; 7] = [
    MEAN_AUROC,
    "SELECT * FROM run_metrics ORDER BY run_id, \"user\", \"offset\"",
    "SELECT * FROM run_confusion ORDER BY run_id, truth",
    "SELECT * FROM run_train_log ORDER BY run_id, epoch",
    "SELECT * FROM run_predictions ORDER BY run_id, t",
    "SELECT * FROM runs ORDER BY run_id",
    "SELECT * FROM run_params ORDER BY run_id, \"key\"",
];

fn registry_with_two_runs() -> (tempfile::TempDir, PathBuf, Registry) {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let root = dir.path().join("registry");
    // Opened while empty, so that indexing must bring the views to life.
    let mut registry = Registry::open(&root).expect("open a new registry");
    for run in [tcn_run(), rf_run()] {
        let folder = write_run(&root, &run);
        registry.index_run(&folder).expect("index the run");
    }
    (dir, root, registry)
}

fn query(registry: &Registry, sql: &str) -> QueryResult {
    registry
        .query(sql)
        .unwrap_or_else(|error| panic!("{sql}: {error}"))
}

fn count(registry: &Registry, table: &str) -> i64 {
    query(registry, &format!("SELECT count(*) FROM {table}")).rows[0][0]
        .as_i64()
        .expect("a count")
}

fn close(a: &Value, b: f64) -> bool {
    a.as_f64().is_some_and(|a| (a - b).abs() < 1e-12)
}

#[test]
fn run_metrics_answers_the_mean_auroc_per_model() {
    let (_dir, _root, registry) = registry_with_two_runs();
    let result = query(&registry, MEAN_AUROC);
    assert_eq!(result.columns, ["model", "auroc"]);
    assert_eq!(result.rows.len(), 2);
    assert_eq!(result.rows[0][0], Value::Text("rf".into()));
    assert!(close(&result.rows[0][1], 0.65), "{:?}", result.rows[0]);
    assert_eq!(result.rows[1][0], Value::Text("tcn".into()));
    assert!(close(&result.rows[1][1], 0.85), "{:?}", result.rows[1]);

    // The brief's query, as written.
    let short = query(
        &registry,
        r#"SELECT model, avg(value) FROM run_metrics WHERE metric='auroc' AND class='macro' AND "offset"=0 GROUP BY model"#,
    );
    assert_eq!(short.rows.len(), 2);

    let joined = query(
        &registry,
        "SELECT * FROM run_metrics WHERE model = 'tcn' ORDER BY \"user\", \"offset\"",
    );
    // The file's columns, then the run's identity from `runs`.
    let mut expected = rows::METRICS.column_names();
    expected.extend(["arch", "protocol", "fold", "seed", "arm", "day", "status"]);
    assert_eq!(joined.columns, expected);
    let row = &joined.rows[0];
    let at = |name: &str| &row[joined.column(name).expect("a column")];
    assert_eq!(at("offset"), &Value::Int(-10));
    assert_eq!(at("arch"), &Value::Text("tcn".into()));
    assert_eq!(at("fold"), &Value::Text("1".into()));
    assert_eq!(at("seed"), &Value::Int(7));
    assert_eq!(at("arm"), &Value::Null);
    assert_eq!(at("status"), &Value::Text("done".into()));
    assert_eq!(at("n"), &Value::Int(300));

    assert_eq!(count(&registry, "predictions"), 4);
    assert_eq!(count(&registry, "confusion"), 4);
    assert_eq!(count(&registry, "train_log"), 4);
    let probabilities = query(
        &registry,
        "SELECT p_sa, label FROM run_predictions WHERE model = 'tcn' ORDER BY t",
    );
    assert_eq!(probabilities.rows[0], [Value::Float(0.1), Value::Int(1)]);

    let lr = query(
        &registry,
        "SELECT number FROM run_params WHERE \"key\" = 'lr' AND run_id = 'run-tcn-1'",
    );
    assert_eq!(lr.rows, [[Value::Float(1e-3)]]);
    let nested = query(
        &registry,
        "SELECT \"value\" FROM run_params WHERE \"key\" = 'opt.name' LIMIT 1",
    );
    assert_eq!(nested.rows, [[Value::Text("adam".into())]]);

    let times = query(
        &registry,
        "SELECT started_at, finished_at FROM runs WHERE run_id = 'run-tcn-1'",
    );
    assert_eq!(
        times.rows[0],
        [
            Value::Text("2024-05-01T10:00:00Z".into()),
            Value::Text("2024-05-01T10:05:30.5Z".into())
        ]
    );

    let model = registry
        .model("run-tcn-1")
        .expect("read a model")
        .expect("the tcn run has a model");
    assert_eq!(model.arch, "tcn");
    assert!(model.dir.join("weights.bin").is_file());
    let runs = registry.runs_of("paper-loso").expect("list runs");
    assert_eq!(
        runs.iter()
            .map(|run| run.record.run_id.as_str())
            .collect::<Vec<_>>(),
        ["run-rf-1", "run-tcn-1"]
    );
    assert_eq!(
        runs[1].record.params["channels"],
        serde_json::json!([16, 32, 64])
    );
    assert_eq!(
        runs[1].record.started_at.as_deref(),
        Some("2024-05-01T10:00:00Z")
    );
    assert!(runs[1].dir.join("run.json").is_file());
    let done = registry.done_run_ids().expect("done runs");
    assert_eq!(
        done.into_iter().collect::<Vec<_>>(),
        ["run-rf-1", "run-tcn-1"]
    );
}

#[test]
fn an_empty_registry_has_every_view_with_zero_rows() {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let registry = Registry::open(dir.path().join("registry")).expect("open");
    // The views' columns and types are the contract's, taken from the one place that says them.
    for kind in rows::KINDS {
        let result = query(&registry, &format!("SELECT * FROM {}", kind.name));
        assert_eq!(result.columns, kind.column_names(), "{}", kind.name);
        assert!(result.rows.is_empty(), "{}", kind.name);
        assert_eq!(
            view_types(&registry, kind),
            contract_types(kind),
            "{}",
            kind.name
        );
    }
    for view in [
        "run_metrics",
        "experiment_fits",
        "run_predictions",
        "run_confusion",
        "run_train_log",
        "runs",
        "experiments",
        "models",
        "deployments",
    ] {
        assert_eq!(count(&registry, view), 0, "{view}");
    }
    let typed = query(
        &registry,
        "SELECT typeof(\"offset\"), typeof(value) FROM (SELECT * FROM metrics UNION ALL SELECT NULL, NULL, NULL, NULL, NULL, 1, NULL, NULL, 0.5, NULL, NULL)",
    );
    assert_eq!(
        typed.rows[0],
        [Value::Text("INTEGER".into()), Value::Text("DOUBLE".into())]
    );
    let mean = query(&registry, MEAN_AUROC);
    assert_eq!(mean.columns, ["model", "auroc"]);
    assert!(mean.rows.is_empty());
}

#[test]
fn wrong_sql_returns_duckdbs_message_and_changes_nothing() {
    let (_dir, _root, registry) = registry_with_two_runs();
    let before: Vec<QueryResult> = PROBES.iter().map(|sql| query(&registry, sql)).collect();
    let cases = [
        ("SELEC model FROM runs", "syntax error"),
        ("SELECT no_such_column FROM runs", "no_such_column"),
        ("SELECT * FROM no_such_table", "no_such_table"),
    ];
    for (sql, needle) in cases {
        match registry.query(sql) {
            Err(RegistryError::Query {
                sql: echoed,
                message,
            }) => {
                assert_eq!(echoed, sql);
                assert!(message.contains(needle), "{sql}: {message}");
            }
            other => panic!("{sql}: expected a query error, got {other:?}"),
        }
    }
    let error = registry
        .query("SELECT no_such_column FROM runs")
        .expect_err("a binder error");
    assert!(
        error.to_string().contains("Binder Error"),
        "DuckDB's own words: {error}"
    );
    assert!(
        !error.to_string().contains("FROM query("),
        "no excerpt of the registry's wrapper: {error}"
    );
    let after: Vec<QueryResult> = PROBES.iter().map(|sql| query(&registry, sql)).collect();
    assert_eq!(before, after);
}

#[test]
fn destructive_sql_through_query_has_no_effect() {
    let (dir, root, registry) = registry_with_two_runs();
    let before: Vec<QueryResult> = PROBES.iter().map(|sql| query(&registry, sql)).collect();
    let copy = dir.path().join("copied.csv");
    let attempts = [
        "DELETE FROM runs".to_owned(),
        "DROP VIEW metrics".to_owned(),
        "DROP TABLE runs".to_owned(),
        "UPDATE runs SET status = 'failed'".to_owned(),
        "INSERT INTO experiments (name) VALUES ('intruder')".to_owned(),
        "CREATE TABLE intruder AS SELECT 1".to_owned(),
        "CREATE OR REPLACE VIEW metrics AS SELECT 1".to_owned(),
        "COMMIT; DELETE FROM runs".to_owned(),
        "SELECT 1; DELETE FROM runs".to_owned(),
        "DELETE FROM runs; SELECT 1".to_owned(),
        "'); DELETE FROM runs; --".to_owned(),
        "SELECT 1'); DELETE FROM runs; SELECT ('".to_owned(),
        format!("COPY runs TO '{}'", copy.display()),
        "ATTACH ':memory:' AS other".to_owned(),
        "CHECKPOINT".to_owned(),
        "SET threads = 1".to_owned(),
    ];
    for sql in &attempts {
        let error = registry.query(sql).expect_err(sql);
        assert!(
            matches!(error, RegistryError::Query { .. }),
            "{sql}: {error}"
        );
    }
    let refused = registry.query("DELETE FROM runs").expect_err("refused");
    assert!(
        refused.to_string().contains("read-only statement"),
        "{refused}"
    );
    assert!(!copy.exists(), "COPY wrote nothing");
    let after: Vec<QueryResult> = PROBES.iter().map(|sql| query(&registry, sql)).collect();
    assert_eq!(before, after, "the same handle sees no change");
    drop(registry);
    let reopened = Registry::open(&root).expect("reopen");
    let persisted: Vec<QueryResult> = PROBES.iter().map(|sql| query(&reopened, sql)).collect();
    assert_eq!(before, persisted, "the file holds no change");
    assert_eq!(count(&reopened, "experiments"), 1);
}

#[test]
fn read_only_statements_other_than_select_work() {
    let (_dir, _root, registry) = registry_with_two_runs();
    let described = query(&registry, "DESCRIBE runs");
    assert!(
        described
            .rows
            .iter()
            .any(|row| row[0] == Value::Text("params".into()))
    );
    assert!(query(&registry, "SHOW TABLES").rows.len() >= 6);
    let cte = query(
        &registry,
        "WITH t AS (SELECT model FROM runs) FROM t ORDER BY model;",
    );
    assert_eq!(
        cte.rows,
        [[Value::Text("rf".into())], [Value::Text("tcn".into())]]
    );
    let quoted = query(&registry, "SELECT 'it''s' AS said, ';' AS semi");
    assert_eq!(
        quoted.rows,
        [[Value::Text("it's".into()), Value::Text(";".into())]]
    );
}

#[test]
fn rebuild_reproduces_the_same_query_results() {
    let (_dir, root, mut registry) = registry_with_two_runs();
    registry
        .add_experiment(
            "paper-loso",
            "experiments/paper-loso.yaml",
            "name: paper-loso\nseeds: [0]\n",
        )
        .expect("add the experiment");
    let deployment = registry
        .record_deployment(NewDeployment {
            suit: "suit-a",
            model_id: "run-tcn-1",
            outcome: "acked",
            detail: None,
        })
        .expect("record a deployment");
    let failed = FakeRun {
        status: RunStatus::Failed,
        error: Some("diverged"),
        ..FakeRun::done("run-tf-1", "tf", "transformer", 2, vec![])
    };
    registry
        .index_run(write_run(&root, &failed))
        .expect("index the failed run");
    let extra = [
        "SELECT * FROM experiments ORDER BY name",
        "SELECT * FROM models ORDER BY model_id",
        "SELECT * FROM deployments ORDER BY id",
    ];
    let probes: Vec<&str> = PROBES.iter().copied().chain(extra).collect();
    let before: Vec<QueryResult> = probes.iter().map(|sql| query(&registry, sql)).collect();
    assert_eq!(before[5].rows.len(), 3, "three runs");
    drop(registry);

    let (rebuilt, report) = Registry::rebuild(&root).expect("rebuild over the old catalog");
    assert_eq!(report.indexed, ["run-rf-1", "run-tcn-1", "run-tf-1"]);
    assert!(report.skipped.is_empty(), "{:?}", report.skipped);
    assert_eq!((report.experiments, report.deployments), (1, 1));
    let after: Vec<QueryResult> = probes.iter().map(|sql| query(&rebuilt, sql)).collect();
    assert_eq!(before, after);
    assert_eq!(
        rebuilt.deployments_for("suit-a").expect("deployments"),
        [deployment]
    );
    drop(rebuilt);

    // From nothing but the files.
    std::fs::remove_file(root.join("gaitcast.duckdb")).expect("remove the catalog");
    let (rebuilt, _) = Registry::rebuild(&root).expect("rebuild from the files alone");
    let again: Vec<QueryResult> = probes.iter().map(|sql| query(&rebuilt, sql)).collect();
    assert_eq!(before, again);
    let spec = rebuilt
        .experiment("paper-loso")
        .expect("read")
        .expect("the experiment");
    assert_eq!(
        spec.spec_yaml.as_deref(),
        Some("name: paper-loso\nseeds: [0]\n")
    );
    assert_eq!(
        spec.spec_path.as_deref(),
        Some("experiments/paper-loso.yaml")
    );
    drop(rebuilt);

    // A catalog that is not a DuckDB file at all is replaced.
    std::fs::write(root.join("gaitcast.duckdb"), b"not a database").expect("corrupt the catalog");
    let (rebuilt, _) = Registry::rebuild(&root).expect("rebuild over garbage");
    assert_eq!(query(&rebuilt, MEAN_AUROC), before[0]);
}

#[test]
fn a_failed_run_is_indexed_with_its_error() {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let root = dir.path().join("registry");
    let mut registry = Registry::open(&root).expect("open");
    let failed = FakeRun {
        status: RunStatus::Failed,
        error: Some("NaN loss at epoch 3"),
        ..FakeRun::done("run-failed", "tcn", "tcn", 3, vec![])
    };
    let record = registry
        .index_run(write_run(&root, &failed))
        .expect("index a failed run");
    assert_eq!(record.status, RunStatus::Failed);
    let rows = query(&registry, "SELECT status, error, model FROM runs");
    assert_eq!(
        rows.rows,
        [[
            Value::Text("failed".into()),
            Value::Text("NaN loss at epoch 3".into()),
            Value::Text("tcn".into())
        ]]
    );
    assert!(
        registry.done_run_ids().expect("done runs").is_empty(),
        "a failed run is redone on resume"
    );
    assert_eq!(
        count(&registry, "run_metrics"),
        0,
        "no Parquet files, empty views"
    );
    assert_eq!(count(&registry, "models"), 0);
    let entry = registry.run("run-failed").expect("read").expect("the run");
    assert_eq!(entry.record.error.as_deref(), Some("NaN loss at epoch 3"));
}

#[test]
fn half_written_tmp_folders_are_ignored() {
    let (_dir, root, mut registry) = registry_with_two_runs();
    let tmp = root.join("runs").join(".tmp-run-half-4242");
    std::fs::create_dir_all(&tmp).expect("create a half-written run");
    std::fs::write(tmp.join("run.json"), "{\"run_id\": \"run-ha").expect("half a run.json");
    std::fs::write(tmp.join("metrics.parquet"), b"PAR1 truncated").expect("half a Parquet file");
    for name in ["predictions", "confusion", "train_log"] {
        std::fs::write(tmp.join(format!("{name}.parquet")), b"PAR1").expect("half a Parquet file");
    }
    for view in [
        "metrics",
        "predictions",
        "confusion",
        "train_log",
        "run_metrics",
    ] {
        assert!(
            count(&registry, view) > 0,
            "{view} reads the complete runs only"
        );
    }
    let error = registry
        .index_run(&tmp)
        .expect_err("a dot folder is not indexed");
    assert!(matches!(error, RegistryError::InvalidRun { .. }), "{error}");
    let report = registry.index_new().expect("index new folders");
    assert!(
        report.indexed.is_empty() && report.skipped.is_empty(),
        "{report:?}"
    );
    assert_eq!(count(&registry, "runs"), 2);
    drop(registry);
    let (rebuilt, report) = Registry::rebuild(&root).expect("rebuild");
    assert_eq!(report.indexed.len(), 2);
    assert!(report.skipped.is_empty(), "{:?}", report.skipped);
    assert_eq!(count(&rebuilt, "run_metrics"), 6);
}

#[test]
fn bad_run_folders_are_reported_not_fatal() {
    let (_dir, root, mut registry) = registry_with_two_runs();
    let bad = root.join("runs").join("run-bad");
    std::fs::create_dir_all(&bad).expect("create a bad run");
    std::fs::write(bad.join("run.json"), "{\"run_id\": \"other-id\"}")
        .expect("write a bad run.json");
    let odd_time = FakeRun::done("run-odd-time", "tcn", "tcn", 4, vec![("u04", 0, 0.5)]);
    let odd = write_run(&root, &odd_time);
    let json = std::fs::read_to_string(odd.join("run.json"))
        .expect("read")
        .replace("2024-05-01T12:00:00+02:00", "yesterday");
    std::fs::write(odd.join("run.json"), json).expect("write");
    let error = registry.index_run(&odd).expect_err("not a timestamp");
    assert!(
        error.to_string().contains("started_at \"yesterday\""),
        "{error}"
    );
    let report = registry.index_changed().expect("index every folder");
    assert!(report.indexed.is_empty());
    assert_eq!(report.skipped.len(), 2, "{report:?}");
    drop(registry);
    let (rebuilt, report) = Registry::rebuild(&root).expect("rebuild skips bad folders");
    assert_eq!(report.indexed, ["run-rf-1", "run-tcn-1"]);
    assert_eq!(report.skipped.len(), 2);
    assert_eq!(count(&rebuilt, "runs"), 2);
}

#[test]
fn indexing_is_idempotent_and_index_new_catches_up() {
    let (_dir, root, mut registry) = registry_with_two_runs();
    registry
        .index_run(root.join("runs").join("run-tcn-1"))
        .expect("index again");
    assert_eq!(count(&registry, "runs"), 2);
    assert_eq!(count(&registry, "models"), 2);
    assert_eq!(count(&registry, "run_params"), 6);
    let late = FakeRun::done("run-tcn-2", "tcn", "tcn", 2, vec![("u02", 0, 0.5)]);
    write_run(&root, &late);
    assert_eq!(count(&registry, "runs"), 2, "not indexed yet");
    assert_eq!(
        registry.done_run_ids().expect("done").len(),
        3,
        "done is what the folders say, indexed or not"
    );
    let report = registry.index_new().expect("catch up");
    assert_eq!(report.indexed, ["run-tcn-2"]);
    assert_eq!(count(&registry, "runs"), 3);
    assert_eq!(registry.done_run_ids().expect("done").len(), 3);
    assert_eq!(count(&registry, "run_metrics"), 7);
    let elsewhere = tempfile::tempdir().expect("a temporary folder");
    let error = registry
        .index_run(elsewhere.path())
        .expect_err("not under runs/");
    assert!(
        error
            .to_string()
            .contains("not a run folder of the registry"),
        "{error}"
    );
}

#[test]
fn a_moved_registry_reads_its_runs_at_the_new_place() {
    let (dir, root, registry) = registry_with_two_runs();
    let before = query(&registry, PROBES[1]);
    drop(registry);
    let moved = dir.path().join("moved [copy]");
    std::fs::rename(&root, &moved).expect("move the registry");
    let registry = Registry::open_read_only(&moved).expect("open the moved registry read-only");
    assert_eq!(query(&registry, PROBES[1]), before);
    drop(registry);
    let registry = Registry::open(&moved).expect("open the moved registry");
    assert_eq!(query(&registry, PROBES[1]), before);
    assert!(
        registry.runs_of("paper-loso").expect("runs")[0]
            .dir
            .starts_with(moved.canonicalize().expect("canonical"))
    );
}

#[test]
fn read_only_handles_query_and_refuse_writes() {
    let (_dir, root, registry) = registry_with_two_runs();
    let before = query(&registry, MEAN_AUROC);
    let error = Registry::open_read_only(&root).expect_err("a writer holds it in this process");
    assert!(
        matches!(error, RegistryError::AlreadyOpen { .. }),
        "{error}"
    );
    drop(registry);
    let mut reader = Registry::open_read_only(&root).expect("open read-only");
    let second = Registry::open_read_only(&root).expect("a second reader");
    assert_eq!(reader.access(), Access::ReadOnly);
    assert_eq!(query(&reader, MEAN_AUROC), before);
    assert_eq!(query(&second, MEAN_AUROC), before);
    let error = reader
        .index_run(root.join("runs").join("run-tcn-1"))
        .expect_err("read-only");
    assert!(matches!(error, RegistryError::ReadOnly { .. }), "{error}");
    let error = reader.record_deployment(NewDeployment {
        suit: "s",
        model_id: "m",
        outcome: "acked",
        detail: None,
    });
    assert!(matches!(error, Err(RegistryError::ReadOnly { .. })));
    assert!(
        Registry::open(&root).is_err(),
        "no writer beside readers in one process"
    );
    let missing = tempfile::tempdir().expect("a temporary folder");
    let error = Registry::open_read_only(missing.path()).expect_err("no catalog");
    assert!(matches!(error, RegistryError::NoCatalog { .. }), "{error}");
}

#[test]
fn deployments_are_recorded_per_suit() {
    let (_dir, root, mut registry) = registry_with_two_runs();
    let first = registry
        .record_deployment(NewDeployment {
            suit: "suit-a",
            model_id: "run-tcn-1",
            outcome: "published",
            detail: None,
        })
        .expect("record");
    let second = registry
        .record_deployment(NewDeployment {
            suit: "suit-a",
            model_id: "run-rf-1",
            outcome: "rejected",
            detail: Some("bad signature"),
        })
        .expect("record");
    registry
        .record_deployment(NewDeployment {
            suit: "suit-b",
            model_id: "run-tcn-1",
            outcome: "acked",
            detail: None,
        })
        .expect("record");
    assert_eq!((first.id, second.id), (1, 2));
    assert!(first.published_at.ends_with('Z'), "{}", first.published_at);
    assert_eq!(
        registry.deployments_for("suit-a").expect("list"),
        [first, second]
    );
    assert_eq!(registry.deployments_for("suit-b").expect("list").len(), 1);
    assert!(registry.deployments_for("suit-c").expect("list").is_empty());
    let log = std::fs::read_to_string(root.join("deployments.jsonl")).expect("the log");
    assert_eq!(log.lines().count(), 3);
}

#[test]
fn results_render_as_csv_and_json() {
    let (_dir, _root, registry) = registry_with_two_runs();
    let result = query(
        &registry,
        r#"SELECT model, "user", value, n, NULL AS note, 'a, "b"' AS odd FROM run_metrics
           WHERE "offset" = 0 ORDER BY model, "user""#,
    );
    assert_eq!(
        result.to_csv(),
        "model,user,value,n,note,odd\n\
         rf,u01,0.7,300,,\"a, \"\"b\"\"\"\n\
         rf,u02,0.6,300,,\"a, \"\"b\"\"\"\n\
         tcn,u01,0.9,300,,\"a, \"\"b\"\"\"\n\
         tcn,u02,0.8,300,,\"a, \"\"b\"\"\"\n"
    );
    let json: serde_json::Value = serde_json::from_str(&result.to_json()).expect("valid JSON");
    assert_eq!(
        json[0],
        serde_json::json!({ "model": "rf", "user": "u01", "value": 0.7, "n": 300, "note": null, "odd": "a, \"b\"" })
    );
    assert_eq!(json.as_array().map(Vec::len), Some(4));
    let table = result.to_table();
    assert!(
        table.starts_with("model  user  value    n  note  odd\n"),
        "{table}"
    );
    assert!(table.ends_with("(4 rows)\n"), "{table}");
}

const HOLDER_ENV: &str = "GAITCAST_REGISTRY_TEST_LOCK_HOLDER";

/// Not a test on its own: the child process of
/// `open_fails_clearly_while_another_process_writes`, holding the registry open until told.
#[test]
fn lock_holder_child() {
    let Ok(root) = std::env::var(HOLDER_ENV) else {
        return;
    };
    let root = PathBuf::from(root);
    let registry = Registry::open(&root).expect("the child opens the registry");
    std::fs::write(root.join("holder-ready"), b"").expect("say ready");
    let deadline = Instant::now() + Duration::from_secs(120);
    while !root.join("holder-release").exists() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    drop(registry);
}

#[test]
fn open_fails_clearly_while_another_process_writes() {
    let (_dir, root, registry) = registry_with_two_runs();
    let expected = query(&registry, MEAN_AUROC);
    drop(registry);
    let mut child = Command::new(std::env::current_exe().expect("this test binary"))
        .args(["lock_holder_child", "--exact", "--test-threads=1"])
        .env(HOLDER_ENV, &root)
        .stdout(Stdio::null())
        .spawn()
        .expect("start the child");
    let deadline = Instant::now() + Duration::from_secs(120);
    while !root.join("holder-ready").exists() {
        assert!(
            Instant::now() < deadline,
            "the child never opened the registry"
        );
        assert!(
            child.try_wait().expect("poll the child").is_none(),
            "the child exited early"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let error = Registry::open(&root).expect_err("locked by the child");
    assert!(matches!(error, RegistryError::Locked { .. }), "{error}");
    let message = error.to_string();
    assert!(
        message.contains("locked by another process") && message.contains("gaitcast.duckdb"),
        "{message}"
    );
    assert!(matches!(
        Registry::open_read_only(&root),
        Err(RegistryError::Locked { .. })
    ));
    let (mut snapshot, report) = Registry::snapshot(&root).expect("a snapshot needs no lock");
    assert_eq!(report.indexed.len(), 2);
    assert_eq!(query(&snapshot, MEAN_AUROC), expected);
    assert!(matches!(
        snapshot.index_new(),
        Err(RegistryError::ReadOnly { .. })
    ));
    std::fs::write(root.join("holder-release"), b"").expect("release the child");
    assert!(child.wait().expect("wait for the child").success());
    let registry = Registry::open(&root).expect("free again");
    assert_eq!(query(&registry, MEAN_AUROC), expected);
}

/// The SQL type of every column of a view, as DuckDB reports it (one row of NULLs when the view
/// is empty, so an empty view's casts are checked too).
fn view_types(registry: &Registry, kind: &Kind) -> Vec<String> {
    let types: Vec<String> = kind
        .columns
        .iter()
        .map(|column| format!("typeof(v.\"{}\")", column.name))
        .collect();
    let sql = format!(
        "SELECT {} FROM (SELECT 1 AS one) LEFT JOIN (SELECT * FROM {} LIMIT 1) AS v ON true",
        types.join(", "),
        kind.name
    );
    query(registry, &sql).rows[0]
        .iter()
        .map(|value| match value {
            Value::Text(text) => text.clone(),
            other => panic!("typeof gave {other:?}"),
        })
        .collect()
}

fn contract_types(kind: &Kind) -> Vec<String> {
    kind.columns
        .iter()
        .map(|column| column.ty.sql().to_owned())
        .collect()
}

/// The value a query gives for `cell` of a column of type `ty`.
fn value_of(cell: OwnedCell, ty: rows::ColumnType) -> Value {
    match cell {
        OwnedCell::Text(Some(text)) => Value::Text(text),
        OwnedCell::Int(Some(number)) => Value::Int(number),
        // The registry reads a FLOAT as the shortest decimal that is that f32 (0.1, not
        // 0.10000000149011612).
        OwnedCell::Float(Some(number)) if ty == rows::ColumnType::F32 => {
            Value::Float((number as f32).to_string().parse().expect("a float"))
        }
        OwnedCell::Float(Some(number)) => Value::Float(number),
        OwnedCell::Bool(Some(flag)) => Value::Bool(flag),
        _ => Value::Null,
    }
}

/// Writes `rows` as the file of their kind in `<root>/<kind dir>/<folder>/` through the
/// contract's writer, and checks that its reader gives them back whole (NULLs included).
fn write_and_read_back<R: Row + Clone + PartialEq + std::fmt::Debug>(
    root: &Path,
    folder: &str,
    shared: &[&str],
    rows: &[R],
) {
    let dir = root.join(R::KIND.dir).join(folder);
    std::fs::create_dir_all(&dir).expect("create the folder");
    let file = dir.join(R::KIND.file_name());
    rows::write_file(&file, shared, rows).expect("write the rows");
    let back = rows::read_file::<R>(&file).expect("read the rows back");
    let expected: Vec<(Vec<String>, R)> = rows
        .iter()
        .map(|row| (shared.iter().map(|s| s.to_string()).collect(), row.clone()))
        .collect();
    assert_eq!(back, expected, "{}", R::KIND.name);
}

/// Checks that the registry's view of `R::KIND` holds exactly the cells of `rows`, in the
/// contract's columns and types.
fn view_holds<R: Row>(registry: &Registry, shared: &[&str], rows: &[R]) {
    let kind = R::KIND;
    let result = query(registry, &format!("SELECT * FROM {}", kind.name));
    assert_eq!(result.columns, kind.column_names(), "{}", kind.name);
    let expected: Vec<Vec<Value>> = rows
        .iter()
        .map(|row| {
            rows::cells(shared, row)
                .into_iter()
                .zip(kind.columns)
                .map(|(cell, column)| value_of(cell, column.ty))
                .collect()
        })
        .collect();
    assert_eq!(result.rows, expected, "{}", kind.name);
    assert_eq!(
        view_types(registry, kind),
        contract_types(kind),
        "{}",
        kind.name
    );
}

fn suit_key(sequence: &str) -> SuitKey {
    SuitKey {
        model_id: "r1".into(),
        experiment: "paper-loso".into(),
        model: "tcn".into(),
        sequence: sequence.into(),
        user: "u01".into(),
    }
}

#[test]
fn every_parquet_kind_round_trips_through_its_writer_reader_and_view() {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let root = dir.path().join("registry");
    let run = ["r1", "paper-loso", "tcn"];
    let metrics = vec![
        MetricRow {
            dataset: "hugadb".into(),
            user: "u01".into(),
            offset: -3,
            metric: "auroc".into(),
            class: "macro".into(),
            value: Some(0.91),
            n: 300,
            n_classes: Some(3),
        },
        MetricRow {
            dataset: "hugadb".into(),
            user: "u02".into(),
            offset: 0,
            metric: "auroc".into(),
            class: "macro".into(),
            value: None,
            n: 12,
            n_classes: None,
        },
    ];
    let predictions = vec![
        PredictionRow {
            dataset: "hugadb".into(),
            user: "u01".into(),
            sequence: "s1".into(),
            t: 7,
            offset: 2,
            p: [0.125, 0.75, 0.125],
            label: -1,
        },
        PredictionRow {
            dataset: "hugadb".into(),
            user: "u01".into(),
            sequence: "s1".into(),
            t: 8,
            offset: 2,
            p: [0.1, 0.2, 0.7],
            label: 2,
        },
    ];
    let confusion = vec![ConfusionRow {
        dataset: "hugadb".into(),
        user: "u01".into(),
        offset: 0,
        truth: "LG".into(),
        predicted: "SA".into(),
        count: 40,
    }];
    let train_log = vec![
        TrainLogRow {
            epoch: 0,
            train_loss: 1.5,
            val_loss: None,
            val_auroc: None,
            seconds: 2.0,
        },
        TrainLogRow {
            epoch: 1,
            train_loss: 0.5,
            val_loss: Some(0.6),
            val_auroc: Some(0.8),
            seconds: 2.5,
        },
    ];
    let days = vec![
        DayRow {
            user: "u01".into(),
            arm: "self-label".into(),
            ordering: 0,
            day: 0,
            added_sequences: 0,
            pseudo_label_accuracy: None,
            pseudo_label_coverage: None,
            auroc: Some(0.8),
            n: 100,
            n_classes: Some(3),
            delta: Some(-12),
            pseudo_label_without_truth: None,
            sequences: Some("u01_02,u01_05".into()),
        },
        DayRow {
            user: "u01".into(),
            arm: "self-label".into(),
            ordering: 0,
            day: 1,
            added_sequences: 4,
            pseudo_label_accuracy: Some(0.9),
            pseudo_label_coverage: Some(0.75),
            auroc: None,
            n: 0,
            n_classes: Some(2),
            delta: None,
            pseudo_label_without_truth: Some(0.12),
            sequences: None,
        },
    ];
    let fits = vec![
        FitRow {
            day: 0,
            epochs_run: 12,
            best_epoch: Some(9),
            train_loss: Some(0.4),
            chance_loss: Some(1.0),
            val_loss: Some(0.5),
            val_auroc: Some(0.9),
            val_sequences: 6,
            val_users: "u02,u03".into(),
            validation: "a share of every training user's sequences".into(),
            learned: true,
            reasons: String::new(),
        },
        FitRow {
            day: 1,
            epochs_run: 0,
            best_epoch: None,
            train_loss: None,
            chance_loss: None,
            val_loss: None,
            val_auroc: None,
            val_sequences: 0,
            val_users: String::new(),
            validation: "none".into(),
            learned: false,
            reasons: "training loss 0.95 x chance".into(),
        },
    ];
    let pseudo_labels = vec![
        PseudoLabelRow {
            user: "u01".into(),
            arm: "self-label".into(),
            ordering: 0,
            day: 1,
            truth: "LG".into(),
            label: "SA".into(),
            count: 17,
        },
        PseudoLabelRow {
            user: "u01".into(),
            arm: "self-label".into(),
            ordering: 0,
            day: 1,
            truth: "none".into(),
            label: "LG".into(),
            count: 3,
        },
    ];
    let steps = vec![
        SuitStepRow {
            key: suit_key("s1"),
            leg: "left".into(),
            t1: 10,
            t2: 30,
            t3: 55,
            detected_at: 31,
            detected_s: 0.31,
            class: "LG".into(),
            truth: Some("LG".into()),
            correct: Some(true),
            p_sa: 0.1,
            p_lg: 0.8,
            p_sd: 0.1,
            kind: Some("transition".into()),
            transition: Some("LG>SA".into()),
        },
        SuitStepRow {
            key: suit_key("s2"),
            leg: "right".into(),
            t1: 60,
            t2: 80,
            t3: 99,
            detected_at: 81,
            detected_s: 0.81,
            class: "SA".into(),
            truth: None,
            correct: None,
            p_sa: 0.5,
            p_lg: 0.25,
            p_sd: 0.25,
            kind: None,
            transition: None,
        },
    ];
    let switches = vec![
        SuitSwitchRow {
            key: suit_key("s1"),
            sample: 120,
            time_s: 1.2,
            from: "LG".into(),
            to: "SA".into(),
            detected: true,
            step_leg: Some("left".into()),
            latency_s: Some(0.25),
            detection_latency_s: Some(0.3),
            first_step_t2: Some(130),
            lag_steps: Some(-1),
            lag_s: Some(-0.4),
        },
        SuitSwitchRow {
            key: suit_key("s2"),
            sample: 400,
            time_s: 4.0,
            from: "SA".into(),
            to: "SD".into(),
            detected: false,
            step_leg: None,
            latency_s: None,
            detection_latency_s: None,
            first_step_t2: Some(420),
            lag_steps: None,
            lag_s: None,
        },
    ];
    write_and_read_back(&root, "r1", &run[..3], &metrics);
    write_and_read_back(&root, "r1", &run[..1], &predictions);
    write_and_read_back(&root, "r1", &run[..1], &confusion);
    write_and_read_back(&root, "r1", &run[..1], &train_log);
    write_and_read_back(&root, "r1", &run[..3], &days);
    write_and_read_back(&root, "r1", &run[..3], &fits);
    write_and_read_back(&root, "r1", &run[..3], &pseudo_labels);
    write_and_read_back(&root, "e1", &["e1"], &steps);
    write_and_read_back(&root, "e1", &["e1"], &switches);

    let registry = Registry::open(&root).expect("open");
    view_holds(&registry, &run[..3], &metrics);
    view_holds(&registry, &run[..1], &predictions);
    view_holds(&registry, &run[..1], &confusion);
    view_holds(&registry, &run[..1], &train_log);
    view_holds(&registry, &run[..3], &days);
    view_holds(&registry, &run[..3], &fits);
    view_holds(&registry, &run[..3], &pseudo_labels);
    view_holds(&registry, &["e1"], &steps);
    view_holds(&registry, &["e1"], &switches);
}
