//! Ingestion against a real DuckDB catalog over real Parquet files written through the
//! contract's writers: re-indexing never duplicates rows, a rebuild from the folders gives the
//! rows incremental indexing gave, a changed or torn file is noticed by `index_new`, a torn
//! file moves its run aside on every path, a catalog of schema 1 (views over the files only)
//! still answers read-only and is upgraded by a writer, and the SQL stays confined.

use std::path::{Path, PathBuf};

use gaitcast_registry::rows::{self, ConfusionRow, FitRow, MetricRow, PredictionRow, TrainLogRow};
use gaitcast_registry::{QueryResult, Registry, RegistryError, RegistryWarning, Value};

/// Writes run `id` (model `model`, macro AUROC `auroc` at offsets 0 and 5 for user `user`) as
/// the runner does: into a dot-folder, renamed into place (over the old one, if any).
fn write_run(root: &Path, id: &str, model: &str, user: &str, auroc: f64) -> PathBuf {
    let runs = root.join("runs");
    let tmp = runs.join(format!(".tmp-{id}"));
    std::fs::create_dir_all(tmp.join("model")).expect("create the run folder");
    let json = serde_json::json!({
        "run_id": id, "experiment": "exp", "model": model, "arch": "tcn",
        "protocol": "cross-validation", "fold": user, "user": user, "seed": 1, "arm": null,
        "day": null, "params": { "lr": 0.001 }, "dataset": "data/synthetic",
        "dataset_fingerprint": "fp", "code_version": "test", "status": "done", "error": null,
        "started_at": "2024-05-01T10:00:00Z", "finished_at": "2024-05-01T10:01:00Z",
        "wall_s": 60.0
    });
    std::fs::write(tmp.join("run.json"), json.to_string()).expect("run.json");
    write_files(&tmp, id, model, user, auroc);
    let dir = runs.join(id);
    // A recomputed run replaces the old folder whole, as the runner does.
    if dir.exists() {
        std::fs::remove_dir_all(&dir).expect("remove the old folder");
    }
    std::fs::rename(&tmp, &dir).expect("rename into place");
    dir
}

/// The run's result files (every run kind).
fn write_files(dir: &Path, id: &str, model: &str, user: &str, auroc: f64) {
    let metrics: Vec<MetricRow> = [0, 5]
        .into_iter()
        .map(|offset| MetricRow {
            dataset: "synthetic".into(),
            user: user.into(),
            offset,
            metric: "auroc".into(),
            class: "macro".into(),
            value: Some(auroc - 0.01 * f64::from(offset)),
            n: 100,
            n_classes: Some(3),
        })
        .collect();
    let confusion = vec![ConfusionRow {
        dataset: "synthetic".into(),
        user: user.into(),
        offset: 0,
        truth: "LG".into(),
        predicted: "LG".into(),
        count: 90,
    }];
    let train_log: Vec<TrainLogRow> = (0..3)
        .map(|epoch| TrainLogRow {
            epoch,
            train_loss: 1.0 / f64::from(epoch + 1),
            val_loss: None,
            val_auroc: Some(auroc),
            seconds: 1.5,
        })
        .collect();
    let fits = vec![FitRow {
        day: 0,
        epochs_run: 3,
        best_epoch: Some(2),
        train_loss: Some(0.3),
        chance_loss: Some(1.0),
        val_loss: None,
        val_auroc: Some(auroc),
        val_sequences: 2,
        val_users: "u9".into(),
        validation: "held-out users".into(),
        learned: true,
        reasons: String::new(),
    }];
    let predictions = vec![PredictionRow {
        dataset: "synthetic".into(),
        user: user.into(),
        sequence: "s1".into(),
        t: 3,
        offset: 0,
        p: [0.25, 0.5, 0.25],
        label: 1,
    }];
    let identity = [id, "exp", model];
    let file = |kind: &rows::Kind| dir.join(kind.file_name());
    rows::write_file(&file(&rows::METRICS), &identity, &metrics).expect("metrics");
    rows::write_file(&file(&rows::CONFUSION), &identity[..1], &confusion).expect("confusion");
    rows::write_file(&file(&rows::TRAIN_LOG), &identity[..1], &train_log).expect("train_log");
    rows::write_file(&file(&rows::FITS), &identity, &fits).expect("fits");
    rows::write_file(&file(&rows::PREDICTIONS), &identity[..1], &predictions).expect("predictions");
}

/// Every kind and joined view, each in a stable order: what must not change across indexing
/// paths.
const PROBES: [&str; 13] = [
    "SELECT * FROM metrics ORDER BY ALL",
    "SELECT * FROM confusion ORDER BY ALL",
    "SELECT * FROM train_log ORDER BY ALL",
    "SELECT * FROM fits ORDER BY ALL",
    "SELECT * FROM days ORDER BY ALL",
    "SELECT * FROM predictions ORDER BY ALL",
    "SELECT * FROM run_metrics ORDER BY ALL",
    "SELECT * FROM experiment_metrics ORDER BY ALL",
    "SELECT * FROM run_predictions ORDER BY ALL",
    "SELECT * FROM run_train_log ORDER BY ALL",
    "SELECT * FROM experiment_fits ORDER BY ALL",
    "SELECT * FROM runs ORDER BY ALL",
    "SELECT model, avg(value) FROM run_metrics WHERE \"offset\" = 0 GROUP BY ALL ORDER BY ALL",
];

fn query(registry: &Registry, sql: &str) -> QueryResult {
    registry
        .query(sql)
        .unwrap_or_else(|error| panic!("{sql}: {error}"))
}

fn answers(registry: &Registry) -> Vec<QueryResult> {
    PROBES.iter().map(|sql| query(registry, sql)).collect()
}

fn count(registry: &Registry, sql: &str) -> i64 {
    query(registry, sql).rows[0][0].as_i64().expect("a count")
}

/// A registry with three runs indexed one by one, and the experiment listing them.
fn three_runs() -> (tempfile::TempDir, PathBuf, Registry) {
    let dir = tempfile::tempdir().expect("tempdir");
    let root = dir.path().join("registry");
    let mut registry = Registry::open(&root).expect("open");
    for (id, model, user, auroc) in [
        ("r1", "tcn", "u1", 0.9),
        ("r2", "tcn", "u2", 0.8),
        ("r3", "rf", "u1", 0.7),
    ] {
        let run = write_run(&root, id, model, user, auroc);
        registry.index_run(&run).expect("index");
    }
    let ids: Vec<String> = ["r1", "r2", "r3"].map(String::from).to_vec();
    registry
        .add_experiment_with_runs("exp", "exp.yaml", "name: exp\n", &ids)
        .expect("experiment");
    (dir, root, registry)
}

#[test]
fn indexing_a_run_again_replaces_its_rows_and_never_duplicates_them() {
    let (_dir, root, mut registry) = three_runs();
    let before = answers(&registry);
    assert_eq!(count(&registry, "SELECT count(*) FROM metrics"), 6);
    for _ in 0..2 {
        registry
            .index_run(root.join("runs/r2"))
            .expect("index again");
    }
    assert_eq!(answers(&registry), before, "the same rows, once each");
    let report = registry.index_new().expect("index_new");
    assert!(
        report.indexed.is_empty(),
        "nothing new: {:?}",
        report.indexed
    );
    assert_eq!(answers(&registry), before);

    // The run is recomputed with other results: indexing it replaces its rows.
    write_files(&root.join("runs/r2"), "r2", "tcn", "u2", 0.6);
    registry.index_run(root.join("runs/r2")).expect("reindex");
    let values = query(
        &registry,
        "SELECT value FROM metrics WHERE run_id = 'r2' ORDER BY \"offset\"",
    );
    assert_eq!(
        values.rows,
        [[Value::Float(0.6)], [Value::Float(0.6 - 0.01 * 5.0)]],
        "the new file's rows only"
    );
    assert_eq!(count(&registry, "SELECT count(*) FROM metrics"), 6);
    assert_eq!(count(&registry, "SELECT count(*) FROM train_log"), 9);
}

#[test]
fn index_new_reads_again_the_runs_whose_files_changed() {
    let (_dir, root, mut registry) = three_runs();
    // Recomputed behind the catalog's back (the catalog was busy when it finished).
    write_run(&root, "r3", "rf", "u1", 0.5);
    let report = registry.index_new().expect("index_new");
    assert_eq!(report.indexed, ["r3"], "only the changed run");
    assert!(report.skipped.is_empty(), "{:?}", report.skipped);
    let value = query(
        &registry,
        "SELECT value FROM metrics WHERE run_id = 'r3' AND \"offset\" = 0",
    );
    assert_eq!(value.rows, [[Value::Float(0.5)]]);
    assert_eq!(count(&registry, "SELECT count(*) FROM metrics"), 6);
    // A new run, and a folder removed by hand: the one is read, the other's rows go.
    write_run(&root, "r4", "rf", "u2", 0.65);
    std::fs::remove_dir_all(root.join("runs/r1")).expect("remove r1");
    let report = registry.index_new().expect("index_new");
    assert_eq!(report.indexed, ["r4"]);
    assert_eq!(
        count(
            &registry,
            "SELECT count(*) FROM metrics WHERE run_id = 'r1'"
        ),
        0
    );
    assert_eq!(count(&registry, "SELECT count(*) FROM metrics"), 6);
}

#[test]
fn a_rebuild_and_a_snapshot_give_the_rows_incremental_indexing_gave() {
    let (_dir, root, registry) = three_runs();
    let incremental = answers(&registry);
    assert!(
        incremental
            .iter()
            .take(6)
            .all(|r| !r.rows.is_empty() || r.columns.contains(&"arm".to_owned())),
        "every kind but days has rows"
    );
    drop(registry);
    let (snapshot, report) = Registry::snapshot(&root).expect("snapshot");
    assert_eq!(report.indexed, ["r1", "r2", "r3"]);
    assert_eq!(answers(&snapshot), incremental, "a snapshot");
    drop(snapshot);
    let (rebuilt, report) = Registry::rebuild(&root).expect("rebuild");
    assert_eq!(report.indexed, ["r1", "r2", "r3"]);
    assert!(report.skipped.is_empty(), "{:?}", report.skipped);
    assert_eq!(answers(&rebuilt), incremental, "a rebuild");
    drop(rebuilt);
    let reader = Registry::open_read_only(&root).expect("read-only");
    assert_eq!(answers(&reader), incremental, "read back from the file");
}

/// Keeps the first half of a file: its footer is gone.
fn tear(file: &Path) {
    let bytes = std::fs::read(file).expect("read");
    std::fs::write(file, &bytes[..bytes.len() / 2]).expect("tear");
}

fn damaged_folders(root: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(root.join("runs"))
        .expect("runs")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .filter(|name| name.starts_with(".damaged-"))
        .collect();
    names.sort();
    names
}

#[test]
fn a_torn_file_moves_its_run_aside_on_every_path() {
    let (_dir, root, mut registry) = three_runs();
    // Torn after it was indexed: `index_changed` (what `gaitcast run` does first) notices.
    tear(&root.join("runs/r2/metrics.parquet"));
    let report = registry.index_changed().expect("index_changed");
    assert_eq!(report.skipped.len(), 1, "{:?}", report.skipped);
    let error = &report.skipped[0].error;
    assert!(
        matches!(error, RegistryError::DamagedRun { run_id, .. } if run_id == "r2"),
        "{error}"
    );
    assert!(error.to_string().contains("metrics.parquet"), "{error}");
    assert_eq!(damaged_folders(&root).len(), 1);
    assert!(damaged_folders(&root)[0].starts_with(".damaged-r2-"));
    assert_eq!(
        count(
            &registry,
            "SELECT count(*) FROM metrics WHERE run_id = 'r2'"
        ),
        0,
        "its rows are forgotten"
    );
    assert_eq!(
        count(&registry, "SELECT count(*) FROM runs WHERE run_id = 'r2'"),
        0,
        "and its run"
    );
    assert_eq!(count(&registry, "SELECT count(*) FROM metrics"), 4);

    // Torn before it is indexed: `index_run` refuses it and moves it aside.
    let late = write_run(&root, "r5", "tcn", "u3", 0.9);
    tear(&late.join("train_log.parquet"));
    let error = registry.index_run(&late).expect_err("a damaged run");
    assert!(
        matches!(&error, RegistryError::DamagedRun { run_id, .. } if run_id == "r5"),
        "{error}"
    );
    assert!(!late.exists());
    assert_eq!(
        count(
            &registry,
            "SELECT count(*) FROM train_log WHERE run_id = 'r5'"
        ),
        0
    );
    drop(registry);

    // And a rebuild: the torn run is reported and moved aside, the others are whole.
    let torn = write_run(&root, "r6", "tcn", "u4", 0.9);
    tear(&torn.join("fits.parquet"));
    let (rebuilt, report) = Registry::rebuild(&root).expect("rebuild");
    assert_eq!(report.indexed, ["r1", "r3"]);
    assert!(
        report.skipped.iter().any(
            |s| matches!(&s.error, RegistryError::DamagedRun { run_id, .. } if run_id == "r6")
        ),
        "{:?}",
        report.skipped
    );
    assert_eq!(damaged_folders(&root).len(), 3);
    assert_eq!(count(&rebuilt, "SELECT count(*) FROM metrics"), 4);
    assert_eq!(
        count(&rebuilt, "SELECT count(DISTINCT run_id) FROM fits"),
        2
    );
}

/// Turns a catalog of this build back into what schema 1 wrote: no result tables, each kind a
/// view over the run folders' files (the joined views over those), schema version 1.
fn downgrade_to_schema_1(root: &Path) {
    let db = root.join("gaitcast.duckdb");
    let conn = duckdb::Connection::open(&db).expect("open the catalog directly");
    let glob = |name: &str| format!("{}/runs/[!.]*/{name}.parquet", root.display());
    let mut sql = String::from(
        "DROP VIEW run_metrics; DROP VIEW experiment_metrics; DROP VIEW experiment_days; \
         DROP VIEW run_predictions; DROP VIEW run_confusion; DROP VIEW run_train_log; \
         DROP VIEW experiment_fits; DROP VIEW run_days; DROP VIEW predictions; \
         DROP TABLE ingested;\n",
    );
    for kind in rows::KINDS {
        if kind.name != "predictions" {
            sql.push_str(&format!("DROP TABLE {};\n", kind.name));
        }
    }
    // Schema 1 had no days, pseudo-label or selection views (those kinds came later).
    for kind in rows::KINDS
        .iter()
        .filter(|k| k.dir == "runs" && !["days", "pseudo_labels", "selection"].contains(&k.name))
    {
        sql.push_str(&format!(
            "CREATE VIEW {} AS SELECT * FROM read_parquet('{}', union_by_name = true);\n",
            kind.name,
            glob(kind.name)
        ));
    }
    sql.push_str(
        "CREATE VIEW run_metrics AS SELECT m.*, r.arch FROM metrics AS m JOIN runs AS r USING (run_id);\n\
         DELETE FROM gaitcast_meta;\n\
         INSERT INTO gaitcast_meta VALUES ('schema_version', '1');\n",
    );
    conn.execute_batch(&sql).expect("write a schema-1 catalog");
}

#[test]
fn a_schema_1_catalog_answers_read_only_and_a_writer_upgrades_it() {
    let (_dir, root, registry) = three_runs();
    let expected = answers(&registry);
    drop(registry);
    downgrade_to_schema_1(&root);

    let reader = Registry::open_read_only(&root).expect("a reader of schema 1");
    assert_eq!(
        answers(&reader),
        expected,
        "the views over the files, as schema 1 answered"
    );
    let tables = |registry: &Registry| {
        count(
            registry,
            "SELECT count(*) FROM duckdb_tables() WHERE table_name = 'metrics'",
        )
    };
    assert_eq!(tables(&reader), 0, "a reader changes nothing");
    drop(reader);

    let writer = Registry::open(&root).expect("a writer upgrades it");
    assert_eq!(tables(&writer), 1, "metrics is a table now");
    assert_eq!(
        answers(&writer),
        expected,
        "the same answers from the tables"
    );
    drop(writer);
    let reader = Registry::open_read_only(&root).expect("read-only again");
    assert_eq!(answers(&reader), expected);
    assert_eq!(
        count(
            &reader,
            "SELECT count(*) FROM duckdb_views() WHERE temporary AND NOT internal"
        ),
        0,
        "an upgraded catalog needs no views of the reader's own"
    );
}

#[test]
fn ingestion_and_the_predictions_view_stay_confined_to_the_registry() {
    let (dir, root, registry) = three_runs();
    // Another registry beside it: its files are outside this one's root.
    let other = dir.path().join("other");
    write_run(&other, "x1", "tcn", "u1", 0.5);
    let inside = format!(
        "SELECT count(*) FROM read_parquet('{}/runs/*/metrics.parquet')",
        root.display()
    );
    assert_eq!(count(&registry, &inside), 6);
    let outside = format!(
        "SELECT count(*) FROM read_parquet('{}/runs/*/metrics.parquet')",
        other.display()
    );
    let error = registry.query(&outside).expect_err("outside the root");
    assert!(error.to_string().contains("Permission Error"), "{error}");
    // The catalog was filled under that confinement, and the predictions view reads files.
    assert_eq!(count(&registry, "SELECT count(*) FROM predictions"), 3);
    drop(registry);
    let moved = dir.path().join("moved [x]");
    std::fs::rename(&root, &moved).expect("move");
    let reader = Registry::open_read_only(&moved).expect("the moved registry");
    assert_eq!(count(&reader, "SELECT count(*) FROM predictions"), 3);
    assert_eq!(count(&reader, "SELECT count(*) FROM run_predictions"), 3);
}

/// A rebuild stores `metrics` sorted by metric and class (the order that lets a curve read only
/// the row groups of its metric), whatever the order of the files' rows, and the rows are the
/// ones indexing run by run gave.
#[test]
fn a_rebuild_stores_metrics_in_their_cluster_order() {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let root = dir.path().join("registry");
    let mut registry = Registry::open(&root).expect("open a new registry");
    for (id, user) in [("r3", "u3"), ("r1", "u1"), ("r2", "u2")] {
        let folder = write_run(&root, id, "tcn", user, 0.9);
        // Accuracy and AUROC rows alternate in each file: not the cluster order.
        let metrics: Vec<MetricRow> = (0..4)
            .map(|offset| MetricRow {
                dataset: "synthetic".into(),
                user: user.into(),
                offset,
                metric: if offset % 2 == 0 { "accuracy" } else { "auroc" }.into(),
                class: "macro".into(),
                value: Some(0.5 + 0.1 * f64::from(offset)),
                n: 100,
                n_classes: Some(3),
            })
            .collect();
        rows::write_file(
            &folder.join(rows::METRICS.file_name()),
            &[id, "exp", "tcn"],
            &metrics,
        )
        .expect("metrics");
        registry.index_run(&folder).expect("index the run");
    }
    let columns = "metric, class, run_id, \"offset\", value";
    let stored = |registry: &Registry| {
        query(
            registry,
            &format!("SELECT {columns} FROM metrics ORDER BY rowid"),
        )
    };
    let sorted = query(
        &registry,
        &format!("SELECT {columns} FROM metrics ORDER BY metric, class, run_id, \"offset\""),
    );
    assert_eq!(sorted.rows.len(), 12);
    assert_ne!(
        stored(&registry),
        sorted,
        "indexed run by run, the rows are stored as the files hold them"
    );
    drop(registry);
    let (rebuilt, report) = Registry::rebuild(&root).expect("rebuild");
    assert_eq!(report.indexed, ["r1", "r2", "r3"]);
    assert_eq!(stored(&rebuilt), sorted);
}

#[test]
fn what_the_registry_works_around_is_handed_to_the_caller_in_its_old_words() {
    let (_dir, root, registry) = three_runs();
    assert!(registry.warnings().is_empty(), "{:?}", registry.warnings());
    drop(registry);

    // A reader of a schema-1 catalog answers slowly, and says so.
    downgrade_to_schema_1(&root);
    let reader = Registry::open_read_only(&root).expect("a reader of schema 1");
    let db = root.join("gaitcast.duckdb");
    assert_eq!(
        reader.warnings(),
        [RegistryWarning::LegacyCatalog {
            db: db.clone(),
            schema: "1".into()
        }]
    );
    assert_eq!(
        reader.warnings()[0].to_string(),
        format!(
            "registry: {} was written before the result tables (schema 1): it answers from the \
             run folders' files, slowly; one writable open (`gaitcast registry index`) upgrades it",
            db.display()
        )
    );
    drop(reader);

    // A deployment log whose last append a crash cut: every reading of the log says so.
    let log = root.join("deployments.jsonl");
    let whole = r#"{"id":1,"suit":"suit-01","model_id":"aaaa","published_at":"2026-01-01T00:00:00Z","outcome":"accepted","detail":null}"#;
    std::fs::write(&log, format!("{whole}\n{{\"id\":2,\"suit\":\"su")).expect("a torn log");
    let torn = RegistryWarning::TornDeploymentLine {
        path: log.clone(),
        line: 2,
    };
    assert_eq!(
        torn.to_string(),
        format!(
            "warning: {}: line 2 was cut mid-write (no newline) and is ignored",
            log.display()
        )
    );
    let mut writer = Registry::open(&root).expect("a writer");
    assert_eq!(writer.take_warnings(), std::slice::from_ref(&torn));
    assert!(writer.warnings().is_empty(), "taken once");
    drop(writer);
    // A rebuild reads the log twice (the new catalog's load, then the open): said twice.
    let (rebuilt, report) = Registry::rebuild(&root).expect("rebuild");
    assert_eq!(report.deployments, 1);
    assert_eq!(rebuilt.warnings(), [torn.clone(), torn.clone()]);
    drop(rebuilt);
    let (_, warnings) = gaitcast_registry::append_deployment(
        &root,
        gaitcast_registry::NewDeployment {
            suit: "suit-01",
            model_id: "bbbb",
            outcome: gaitcast_registry::ACCEPTED,
            detail: None,
        },
    )
    .expect("appended");
    assert_eq!(
        warnings,
        [torn],
        "the append cuts the torn line after saying so"
    );
    let (again, warnings) = gaitcast_registry::append_deployment(
        &root,
        gaitcast_registry::NewDeployment {
            suit: "suit-01",
            model_id: "cccc",
            outcome: gaitcast_registry::ACCEPTED,
            detail: None,
        },
    )
    .expect("appended");
    assert!(warnings.is_empty(), "{warnings:?}");
    assert_eq!(again.id, 3);

    // A run whose pages are damaged behind a whole footer: the footer check passes it, and
    // the bulk fill of a snapshot finds it, moves it aside and says so in the error's words.
    let file = root.join("runs/r2/metrics.parquet");
    let mut bytes = std::fs::read(&file).expect("read");
    bytes[4..40].fill(0xff);
    std::fs::write(&file, bytes).expect("damage the first page");
    let (snapshot, report) = Registry::snapshot(&root).expect("snapshot");
    let damaged: Vec<&RegistryError> = report
        .skipped
        .iter()
        .map(|s| &s.error)
        .filter(|e| matches!(e, RegistryError::DamagedRun { run_id, .. } if run_id == "r2"))
        .collect();
    assert_eq!(damaged.len(), 1, "{:?}", report.skipped);
    let said: Vec<String> = snapshot.warnings().iter().map(|w| w.to_string()).collect();
    assert!(
        said.contains(&format!("registry: {}", damaged[0])),
        "{said:?}"
    );
}

/// `metric_means` and `model_curves` (the running sums) against the same aggregates computed
/// over `run_metrics` by DuckDB: group by group, the counts exact and the means and standard
/// deviations within rounding.
fn assert_sums_agree(registry: &Registry, when: &str) {
    let pairs = [
        (
            r#"SELECT model, metric, class, "offset", "rows", "values", mean FROM model_curves
               ORDER BY ALL"#,
            r#"SELECT model, metric, class, "offset", count(*), count(value), avg(value)
               FROM run_metrics GROUP BY ALL ORDER BY ALL"#,
        ),
        (
            r#"SELECT experiment, model, dataset, "user", metric, class, "offset", "rows",
               "values", mean, sd FROM metric_means ORDER BY ALL"#,
            r#"SELECT experiment, model, dataset, "user", metric, class, "offset", count(*),
               count(value), avg(value), stddev_samp(value) FROM metrics
               GROUP BY ALL ORDER BY ALL"#,
        ),
    ];
    for (sums, scan) in pairs {
        let (got, want) = (query(registry, sums), query(registry, scan));
        assert_eq!(got.rows.len(), want.rows.len(), "{when}: groups of {sums}");
        for (g, w) in got.rows.iter().zip(&want.rows) {
            for (a, b) in g.iter().zip(w) {
                match (a, b) {
                    (Value::Float(a), Value::Float(b)) => {
                        assert!((a - b).abs() < 1e-12, "{when}: {g:?} vs {w:?}");
                    }
                    _ => assert_eq!(a, b, "{when}: {g:?} vs {w:?}"),
                }
            }
        }
    }
}

/// A run whose metrics hold a value that is NULL (an AUROC with one class absent).
fn write_run_with_a_null(root: &Path, id: &str) {
    let dir = write_run(root, id, "rf", "u3", 0.75);
    let metrics = vec![MetricRow {
        dataset: "synthetic".into(),
        user: "u3".into(),
        offset: 0,
        metric: "auroc".into(),
        class: "macro".into(),
        value: None,
        n: 10,
        n_classes: Some(1),
    }];
    rows::write_file(
        &dir.join(rows::METRICS.file_name()),
        &[id, "exp", "rf"],
        &metrics,
    )
    .expect("metrics");
}

#[test]
fn the_running_sums_follow_every_index_replace_forget_and_rebuild() {
    let (_dir, root, mut registry) = three_runs();
    assert_sums_agree(&registry, "three runs indexed one by one");
    for (id, model, user, auroc) in [("r4", "tcn", "u3", 0.61), ("r5", "rf", "u2", 0.93)] {
        let run = write_run(&root, id, model, user, auroc);
        registry.index_run(&run).expect("index");
    }
    write_run_with_a_null(&root, "r6");
    registry.index_run(root.join("runs/r6")).expect("index");
    assert_sums_agree(&registry, "with a NULL value");
    assert!(
        count(
            &registry,
            "SELECT count(*) FROM metric_means WHERE \"rows\" > \"values\""
        ) > 0,
        "the NULL counts as a row, not as a value"
    );

    // Replaced (recomputed with other results), then removed by hand.
    write_files(&root.join("runs/r2"), "r2", "tcn", "u2", 0.55);
    registry.index_run(root.join("runs/r2")).expect("reindex");
    assert_sums_agree(&registry, "after a run was replaced");
    std::fs::remove_dir_all(root.join("runs/r4")).expect("remove r4");
    registry.index_new().expect("index_new");
    assert_sums_agree(&registry, "after a run was forgotten");
    // Every group of u3/tcn came from r4: gone with it.
    assert_eq!(
        count(
            &registry,
            "SELECT count(*) FROM metric_sums WHERE model = 'tcn' AND \"user\" = 'u3'"
        ),
        0
    );
    let incremental = query(&registry, "SELECT * FROM model_curves ORDER BY ALL");
    drop(registry);
    let (rebuilt, _) = Registry::rebuild(&root).expect("rebuild");
    assert_sums_agree(&rebuilt, "rebuilt");
    assert_eq!(
        query(&rebuilt, "SELECT * FROM model_curves ORDER BY ALL")
            .rows
            .len(),
        incremental.rows.len()
    );
    drop(rebuilt);
    let (snapshot, _) = Registry::snapshot(&root).expect("snapshot");
    assert_sums_agree(&snapshot, "a snapshot");
}

#[test]
fn a_catalog_without_the_sums_gets_them_on_its_next_open_for_writing() {
    let (_dir, root, registry) = three_runs();
    drop(registry);
    {
        // What a catalog of the build before the sums held: no table, no mark.
        let conn = duckdb::Connection::open(root.join("gaitcast.duckdb")).expect("open");
        conn.execute_batch(
            "DROP VIEW model_curves; DROP VIEW metric_means; DROP TABLE metric_sums;
             DELETE FROM gaitcast_meta WHERE \"key\" = 'metric_sums';
             UPDATE gaitcast_meta SET \"value\" = 'older' WHERE \"key\" = 'contract';",
        )
        .expect("downgrade");
    }
    let registry = Registry::open(&root).expect("open for writing");
    assert_sums_agree(&registry, "upgraded");
    // Three runs, each its own (model, user) group, two offsets each.
    assert_eq!(count(&registry, "SELECT count(*) FROM metric_sums"), 6);
}

/// Sets a folder's modification time `secs` seconds into the past.
fn age(folder: &Path, secs: u64) {
    let then = std::time::SystemTime::now() - std::time::Duration::from_secs(secs);
    std::fs::File::open(folder)
        .and_then(|f| f.set_modified(then))
        .expect("set the folder's time");
}

#[test]
fn index_new_walks_only_when_the_runs_listing_changed() {
    let (_dir, root, mut registry) = three_runs();
    let runs = root.join("runs");
    // The listing last changed ten seconds ago: the first call walks and stores its stamp.
    age(&runs, 10);
    assert!(registry.index_new().expect("index_new").indexed.is_empty());
    let stamp = "SELECT count(*) FROM gaitcast_meta WHERE \"key\" = 'listing.runs'";
    assert_eq!(count(&registry, stamp), 1, "a stamp old enough is kept");

    // A file torn in place leaves the listing as it was: the fast path does not look inside
    // the folders (as documented), the full walk does and moves the run aside.
    tear(&runs.join("r2/metrics.parquet"));
    let report = registry.index_new().expect("index_new");
    assert!(report.skipped.is_empty(), "{:?}", report.skipped);
    let report = registry.index_changed().expect("index_changed");
    assert_eq!(report.skipped.len(), 1, "{:?}", report.skipped);
    assert!(damaged_folders(&root)[0].starts_with(".damaged-r2-"));

    // A run committed by rename changes the listing: it is found, and a stamp this fresh is
    // not stored (a second change in the same clock tick could hide behind it).
    write_run(&root, "r4", "tcn", "u3", 0.7);
    let report = registry.index_new().expect("index_new");
    assert_eq!(report.indexed, ["r4"]);
    assert_eq!(count(&registry, stamp), 0, "a fresh stamp is not kept");
    // Another run right after it, in the same tick as far as the stamp could tell.
    write_run(&root, "r5", "rf", "u3", 0.6);
    assert_eq!(registry.index_new().expect("index_new").indexed, ["r5"]);
    assert_sums_agree(&registry, "after the walks");
}

#[test]
fn a_query_trusts_the_listing_stamp_where_the_link_count_cannot_tell() {
    let (_dir, root, mut registry) = three_runs();
    let runs = root.join("runs");
    // A folder no index can read (its run.json is not a run's), and a run under way beside
    // it: the link count says more subfolders than the catalog has runs, so it cannot decide.
    std::fs::create_dir_all(runs.join("bad")).expect("mkdir");
    std::fs::write(runs.join("bad/run.json"), "{}").expect("run.json");
    std::fs::create_dir_all(runs.join(".tmp-r9")).expect("mkdir");
    assert_eq!(
        registry.unindexed_run_folders(),
        1,
        "listed: the bad folder"
    );
    // An index walks, reports the bad folder, and stores the stamp of a listing older than
    // the racy window: from then on a query trusts it instead of listing.
    age(&runs, 10);
    let report = registry.index_new().expect("index_new");
    assert_eq!(report.skipped.len(), 1, "{:?}", report.skipped);
    assert_eq!(
        registry.unindexed_run_folders(),
        0,
        "the stamp: nothing since the index"
    );
    // A run committed since changes the listing: counted again, the new one with the bad one.
    write_run(&root, "r4", "tcn", "u3", 0.7);
    assert_eq!(registry.unindexed_run_folders(), 2);
    drop(registry);
    // A rebuild stores the stamp too (of a listing older than the racy window).
    age(&runs, 10);
    let (rebuilt, report) = Registry::rebuild(&root).expect("rebuild");
    assert_eq!(report.skipped.len(), 1, "{:?}", report.skipped);
    drop(rebuilt);
    let reader = Registry::open_read_only(&root).expect("read-only");
    assert_eq!(reader.unindexed_run_folders(), 0, "the rebuild's stamp");
}
