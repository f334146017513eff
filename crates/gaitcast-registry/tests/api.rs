//! The typed registry API against a real DuckDB catalog in a temporary folder: model references
//! in each form (with ambiguity and not-found errors), δ through `experiment_runs` (a run shared
//! by two experiments counts for both; an experiment without results is an error naming it),
//! suit histories and the rollback target, and the one opener for readers.

use std::path::Path;
use std::sync::Arc;

use arrow::array::{ArrayRef, Float64Array, Int32Array, Int64Array, StringArray};
use arrow::datatypes::{DataType, Field, Schema};
use arrow::record_batch::RecordBatch;
use gaitcast_registry::{
    Access, ExperimentName, ModelId, ModelRef, NewDeployment, Registry, RegistryError, Resolution,
};
use parquet::arrow::ArrowWriter;

/// One run with a model: its id, the experiment that computed it, the model's name and
/// architecture, and its macro AUROC per (user, offset).
struct Run {
    id: &'static str,
    experiment: &'static str,
    model: &'static str,
    arch: &'static str,
    auroc: Vec<(&'static str, i32, f64)>,
}

fn strings(values: Vec<&str>) -> ArrayRef {
    Arc::new(StringArray::from(values))
}

fn write_run(root: &Path, run: &Run) {
    let dir = root.join("runs").join(run.id);
    std::fs::create_dir_all(dir.join("model")).expect("create the run folder");
    std::fs::write(dir.join("model").join("config.json"), "{}").expect("model file");
    let n = run.auroc.len();
    let columns: Vec<(&str, DataType, ArrayRef)> = vec![
        ("run_id", DataType::Utf8, strings(vec![run.id; n])),
        (
            "experiment",
            DataType::Utf8,
            strings(vec![run.experiment; n]),
        ),
        ("model", DataType::Utf8, strings(vec![run.model; n])),
        (
            "user",
            DataType::Utf8,
            strings(run.auroc.iter().map(|a| a.0).collect()),
        ),
        (
            "offset",
            DataType::Int32,
            Arc::new(Int32Array::from(
                run.auroc.iter().map(|a| a.1).collect::<Vec<_>>(),
            )),
        ),
        ("metric", DataType::Utf8, strings(vec!["auroc"; n])),
        ("class", DataType::Utf8, strings(vec!["macro"; n])),
        (
            "value",
            DataType::Float64,
            Arc::new(Float64Array::from(
                run.auroc.iter().map(|a| a.2).collect::<Vec<_>>(),
            )),
        ),
        (
            "n",
            DataType::Int64,
            Arc::new(Int64Array::from(vec![100_i64; n])),
        ),
    ];
    let schema = Arc::new(Schema::new(
        columns
            .iter()
            .map(|(name, ty, _)| Field::new(*name, ty.clone(), true))
            .collect::<Vec<_>>(),
    ));
    let batch = RecordBatch::try_new(
        schema.clone(),
        columns.into_iter().map(|(_, _, a)| a).collect(),
    )
    .expect("a batch");
    let file = std::fs::File::create(dir.join("metrics.parquet")).expect("create");
    let mut writer = ArrowWriter::try_new(file, schema, None).expect("writer");
    writer.write(&batch).expect("write");
    writer.close().expect("close");
    let json = serde_json::json!({
        "run_id": run.id, "experiment": run.experiment, "model": run.model, "arch": run.arch,
        "protocol": "cross-validation", "fold": 0, "user": "u1", "seed": 0, "arm": null,
        "day": null, "params": {}, "dataset": "data/synthetic", "dataset_fingerprint": "fp",
        "code_version": "test", "status": "done", "error": null,
        "started_at": "2024-05-01T10:00:00Z", "finished_at": "2024-05-01T10:01:00Z",
        "wall_s": 60.0
    });
    std::fs::write(dir.join("run.json"), json.to_string()).expect("run.json");
}

/// Experiment `exp-a` computed three runs: two TCN folds and a forest. `exp-b` asks for one of
/// the same computations (fold `aa22`), so it shares that run without having computed it.
/// `aa11` peaks at offset 0, `aa22` at -5; the forest is best at +5.
fn registry() -> (tempfile::TempDir, Registry) {
    let dir = tempfile::tempdir().expect("tempdir");
    let root = dir.path().join("registry");
    let runs = [
        Run {
            id: "aa11",
            experiment: "exp-a",
            model: "tcn",
            arch: "tcn",
            auroc: vec![("u1", -5, 0.70), ("u1", 0, 0.90), ("u2", 0, 0.86)],
        },
        Run {
            id: "aa22",
            experiment: "exp-a",
            model: "tcn",
            arch: "tcn",
            auroc: vec![("u3", -5, 0.95), ("u3", 0, 0.80)],
        },
        Run {
            id: "bb33",
            experiment: "exp-a",
            model: "rf",
            arch: "random-forest",
            auroc: vec![("u1", 0, 0.60), ("u1", 5, 0.99)],
        },
    ];
    for run in &runs {
        write_run(&root, run);
    }
    let mut registry = Registry::open(&root).expect("open");
    for run in &runs {
        registry
            .index_run(root.join("runs").join(run.id))
            .expect("index");
    }
    let ids = |ids: &[&str]| ids.iter().map(|id| id.to_string()).collect::<Vec<_>>();
    registry
        .add_experiment_with_runs(
            "exp-a",
            "a.yaml",
            "name: exp-a\n",
            &ids(&["aa11", "aa22", "bb33"]),
        )
        .expect("exp-a");
    registry
        .add_experiment_with_runs("exp-b", "b.yaml", "name: exp-b\n", &ids(&["aa22"]))
        .expect("exp-b");
    registry
        .add_experiment_with_runs("exp-empty", "e.yaml", "name: exp-empty\n", &[])
        .expect("exp-empty");
    (dir, registry)
}

fn parse(text: &str) -> ModelRef {
    text.parse().unwrap_or_else(|e| panic!("{text}: {e}"))
}

#[test]
fn references_parse_into_their_three_forms() {
    assert_eq!(parse("best"), ModelRef::Best);
    assert_eq!(
        parse("exp-a:tcn"),
        ModelRef::Of {
            experiment: ExperimentName::new("exp-a").expect("name"),
            model: "tcn".into()
        }
    );
    assert_eq!(parse("aa1"), ModelRef::IdPrefix("aa1".into()));
    for bad in ["a/b", "../x:tcn", "exp-a:", ""] {
        let error = bad.parse::<ModelRef>().expect_err(bad);
        assert!(
            matches!(error, RegistryError::InvalidId { .. }),
            "{bad}: {error}"
        );
    }
}

#[test]
fn a_reference_resolves_by_id_prefix_experiment_model_or_best() {
    let (_dir, registry) = registry();

    let by_id = registry.resolve_model(&parse("bb")).expect("unique prefix");
    assert_eq!(by_id.entry.model_id, "bb33");
    assert_eq!(by_id.how, Resolution::ById);
    assert_eq!(by_id.entry.arch, "random-forest");
    assert!(
        by_id.entry.dir.ends_with("runs/bb33/model"),
        "{:?}",
        by_id.entry.dir
    );

    let full = registry.resolve_model(&parse("aa22")).expect("a full id");
    assert_eq!(full.entry.model_id, "aa22");

    // The best TCN by mean macro AUROC at offset 0: aa11 (0.88) over aa22 (0.80); the forest
    // is never "best".
    let best = registry.resolve_model(&parse("best")).expect("best");
    assert_eq!(best.entry.model_id, "aa11");
    let Resolution::BestTcn { auroc } = best.how else {
        panic!("{:?}", best.how)
    };
    assert!((auroc - 0.88).abs() < 1e-9, "{auroc}");

    // exp-b only shares aa22: its best (only) fold is that one, although exp-a computed it.
    let shared = registry.resolve_model(&parse("exp-b:tcn")).expect("shared");
    assert_eq!(shared.entry.model_id, "aa22");
    assert_eq!(shared.entry.experiment, "exp-a");
    assert_eq!(
        shared.experiment(),
        &ExperimentName::new("exp-b").expect("name")
    );
    assert_eq!(
        shared.how.to_string(),
        "best fold of exp-b:tcn (AUROC 0.800 at offset 0)"
    );
}

#[test]
fn ambiguous_and_unknown_references_say_what_matched() {
    let (_dir, registry) = registry();
    match registry.resolve_model(&parse("aa")) {
        Err(RegistryError::AmbiguousModel { reference, matches }) => {
            assert_eq!(reference, "aa");
            assert_eq!(matches, ["aa11", "aa22"]);
        }
        other => panic!("{other:?}"),
    }
    for reference in ["cc", "exp-a:transformer", "no-such:tcn"] {
        let error = registry
            .resolve_model(&parse(reference))
            .expect_err(reference);
        assert!(matches!(error, RegistryError::NoModel { .. }), "{error}");
        assert!(error.to_string().contains("no model matches"), "{error}");
        assert!(error.to_string().contains(reference), "{error}");
    }
    let error = registry
        .models_matching(&parse("exp-empty:tcn"))
        .expect_err("no models");
    assert!(error.to_string().contains("exp-empty"), "{error}");
}

#[test]
fn every_fold_of_an_experiment_model_goes_through_experiment_runs() {
    let (_dir, registry) = registry();
    let ids = |reference: &str| -> Vec<String> {
        registry
            .models_matching(&parse(reference))
            .expect(reference)
            .into_iter()
            .map(|m| m.model_id.to_string())
            .collect()
    };
    assert_eq!(ids("exp-a:tcn"), ["aa11", "aa22"]);
    assert_eq!(
        ids("exp-b:tcn"),
        ["aa22"],
        "the shared run counts for exp-b"
    );
    assert_eq!(ids("aa1"), ["aa11"]);
    assert_eq!(ids("best"), ["aa11"]);
}

#[test]
fn delta_counts_a_run_shared_by_two_experiments() {
    let (_dir, registry) = registry();
    // exp-b computed nothing itself; through experiment_runs its curve is aa22's: best at -5.
    let b = registry.delta("exp-b", None).expect("δ of exp-b");
    assert_eq!((b.offset, b.model.as_str()), (-5, "tcn"));
    assert!((b.auroc - 0.95).abs() < 1e-9);
    // exp-a averages both folds per offset: -5 → (0.70 + 0.95) / 2, 0 → (0.90 + 0.86 + 0.80) / 3.
    let a = registry.delta("exp-a", None).expect("δ of exp-a");
    assert_eq!(a.offset, 0, "the forest's +5 is never the default curve");
    assert!((a.auroc - 0.853_333_333).abs() < 1e-6, "{}", a.auroc);
    let forest = registry.delta("exp-a", Some("rf")).expect("the forest's δ");
    assert_eq!(forest.offset, 5);
    // A resolved model's δ is that of the experiment its reference named.
    let shared = registry.resolve_model(&parse("exp-b:tcn")).expect("shared");
    assert_eq!(registry.delta_of_model(&shared).expect("δ").offset, -5);
    let by_id = registry.resolve_model(&parse("aa22")).expect("by id");
    assert_eq!(registry.delta_of_model(&by_id).expect("δ").offset, 0);
}

#[test]
fn an_experiment_without_results_gives_no_delta_and_says_which() {
    let (_dir, registry) = registry();
    for (experiment, model) in [
        ("exp-empty", None),
        ("never-run", None),
        ("exp-b", Some("rf")),
    ] {
        let error = registry.delta(experiment, model).expect_err(experiment);
        assert!(matches!(error, RegistryError::NoDelta { .. }), "{error}");
        assert!(error.to_string().contains(experiment), "{error}");
    }
    assert!(matches!(
        registry.delta("a/b", None),
        Err(RegistryError::InvalidId { .. })
    ));
}

#[test]
fn the_rollback_target_is_the_last_other_accepted_model() {
    let (_dir, mut registry) = registry();
    let mut deploy = |suit: &str, model_id: &str, outcome: &str| {
        registry
            .record_deployment(NewDeployment {
                suit,
                model_id,
                outcome,
                detail: None,
            })
            .expect("record");
    };
    deploy("suit-1", "aa11", "accepted");
    deploy("suit-1", "aa22", "accepted");
    deploy("suit-1", "bb33", "rejected");
    deploy("suit-1", "aa22", "accepted");
    deploy("suit-2", "aa11", "accepted");
    deploy("suit-2", "aa11", "accepted");
    deploy("suit-3", "bb33", "timeout");
    deploy("suit-4", "gone99", "accepted");
    deploy("suit-4", "aa11", "accepted");

    let rollback = registry.rollback_target("suit-1").expect("a target");
    assert_eq!(rollback.current, ModelId::new("aa22").expect("id"));
    assert_eq!(rollback.previous.model_id, "aa11");
    assert_eq!(
        registry.suit_history("suit-1").expect("history").serving(),
        Some("aa22")
    );

    for (suit, says) in [
        ("suit-2", "only ever accepted aa11"),
        ("suit-3", "no accepted deployment"),
        ("suit-9", "no accepted deployment"),
        ("suit-4", "gone99, which is no longer in the registry"),
    ] {
        let error = registry.rollback_target(suit).expect_err(suit);
        assert!(matches!(error, RegistryError::NoRollback { .. }), "{error}");
        let text = error.to_string();
        assert!(text.contains(suit) && text.contains(says), "{text}");
    }

    let histories = registry.suit_histories().expect("histories");
    let suits: Vec<&str> = histories.iter().map(|h| h.suit.as_str()).collect();
    assert_eq!(suits, ["suit-1", "suit-2", "suit-3", "suit-4"]);
    assert_eq!(histories[0].deployments.len(), 4);
    assert_eq!(histories[2].serving(), None);

    let error = registry
        .record_deployment(NewDeployment {
            suit: "../x",
            model_id: "aa11",
            outcome: "accepted",
            detail: None,
        })
        .expect_err("a device name that is not a path segment");
    assert!(error.to_string().contains("device name"), "{error}");
}

#[test]
fn readers_open_one_way() {
    let (dir, registry) = registry();
    let root = registry.root().to_path_buf();
    let missing = dir.path().join("nothing-here");
    std::fs::create_dir_all(&missing).expect("mkdir");
    assert!(matches!(
        Registry::open_for_reading(&missing),
        Err(RegistryError::NoCatalog { .. })
    ));
    drop(registry);
    let reader = Registry::open_for_reading(&root).expect("read-only");
    assert_eq!(reader.access(), Access::ReadOnly);
    assert_eq!(reader.delta("exp-b", None).expect("δ").offset, -5);
}

#[test]
fn code_written_sql_binds_its_values() {
    let (_dir, registry) = registry();
    let result = registry
        .query_with(
            "SELECT count(*) FROM experiment_runs WHERE experiment = ? AND run_id <> ?",
            &["exp-a", "bb33"],
        )
        .expect("a bound query");
    assert_eq!(result.rows[0][0].as_i64(), Some(2));
    // A quote in a value is a value, not SQL.
    let result = registry
        .query_with(
            "SELECT count(*) FROM experiments WHERE name = ?",
            &["x' OR '1' = '1"],
        )
        .expect("bound");
    assert_eq!(result.rows[0][0].as_i64(), Some(0));
    // Nothing a statement does stays.
    let _ = registry.query_with(
        "DELETE FROM experiment_runs WHERE experiment = ?",
        &["exp-a"],
    );
    let left = registry
        .query("SELECT count(*) FROM experiment_runs")
        .expect("count");
    assert_eq!(left.rows[0][0].as_i64(), Some(4));
}

#[test]
fn a_deployment_appended_while_the_catalog_was_busy_is_indexed_at_the_next_open() {
    let (dir, reg) = registry();
    let root = reg.root().to_path_buf();
    drop(reg);
    // As `publish` does when the catalog is held: the log only.
    let (appended, warnings) = gaitcast_registry::append_deployment(
        &root,
        gaitcast_registry::NewDeployment {
            suit: "suit-07",
            model_id: "aa11",
            outcome: gaitcast_registry::ACCEPTED,
            detail: Some("while a query held the catalog"),
        },
    )
    .expect("appended without the catalog");
    assert!(warnings.is_empty(), "{warnings:?}");
    let log = std::fs::read_to_string(root.join("deployments.jsonl")).expect("log");
    assert_eq!(log.lines().count(), 1, "{log}");
    let reg = Registry::open(&root).expect("the next writable open");
    let listed = reg.deployments_for("suit-07").expect("list");
    assert_eq!(listed.len(), 1);
    assert_eq!(listed[0].id, appended.id);
    assert_eq!(
        listed[0].detail.as_deref(),
        Some("while a query held the catalog")
    );
    drop(reg);
    // Opening again does not index it twice.
    let reg = Registry::open(&root).expect("open again");
    assert_eq!(reg.deployments_for("suit-07").expect("list").len(), 1);
    drop(dir);
}

#[test]
fn a_reader_reuses_the_stored_views_unless_they_read_another_place() {
    let (dir, reg) = registry();
    let root = reg.root().to_path_buf();
    drop(reg);
    let temporary_views = |reg: &Registry| -> i64 {
        reg.query("SELECT count(*) FROM duckdb_views() WHERE temporary AND NOT internal")
            .expect("views")
            .rows[0][0]
            .as_i64()
            .expect("count")
    };
    let metrics = |reg: &Registry| -> i64 {
        reg.query("SELECT count(*) FROM metrics")
            .expect("metrics")
            .rows[0][0]
            .as_i64()
            .expect("count")
    };
    let reader = Registry::open_read_only(&root).expect("read-only");
    assert_eq!(
        temporary_views(&reader),
        0,
        "the writer's views fit: reused"
    );
    let rows = metrics(&reader);
    assert!(rows > 0);
    drop(reader);
    // Moved: the stored views name the old place, so the reader makes its own.
    let moved = dir.path().join("moved");
    std::fs::rename(&root, &moved).expect("move the registry");
    let reader = Registry::open_read_only(&moved).expect("read-only at the new place");
    assert!(
        temporary_views(&reader) > 0,
        "its own views over the new place"
    );
    assert_eq!(metrics(&reader), rows);
}
