//! Snapshot tests of what the binary prints (insta): `data describe`, `check`, `query` as a
//! table, CSV and JSON, and the message of a wrong query, on a small registry built in a
//! temporary folder from the seeded synthetic generator (3 users, a 4-tree forest: seconds).
//!
//! Volatile values are redacted: the temporary folder, run ids (they hash the code version) and
//! crate versions. Everything else — the data, the fingerprint, the AUROCs — is deterministic
//! (seeded generator, seeded training, results identical across thread counts), so a change in
//! a snapshot is a change in behaviour. Review changes with `cargo insta review`, or accept them
//! with `INSTA_UPDATE=always cargo test --workspace snapshot`.

mod common;

use std::path::Path;
use std::process::Output;

use common::gaitcast;

const TINY: &str = r#"
name: tiny
description: a seconds-long experiment for the snapshot tests
dataset: { path: data/synthetic, features: [left_thigh_angle, right_thigh_angle] }
window: { target-half: 15 }
folds: leave-one-user-out
seeds: [0]
models:
  rf:
    arch: random-forest
    trees: 4
protocol: cross-validation
"#;

/// Standard output then standard error, and the exit status, as one text, with the temporary
/// folder `dir` (as given and as resolved) written `[tmp]`.
fn shown(o: &Output, dir: &Path) -> String {
    let mut text = String::from_utf8_lossy(&o.stdout).into_owned();
    let err = String::from_utf8_lossy(&o.stderr);
    if !err.is_empty() {
        text.push_str("--- stderr ---\n");
        text.push_str(&err);
    }
    text.push_str(&format!(
        "--- exit: {} ---\n",
        o.status.code().unwrap_or(-1)
    ));
    for path in [dir.to_path_buf(), dir.canonicalize().expect("canonical")] {
        text = text.replace(&path.display().to_string(), "[tmp]");
    }
    text
}

/// Runs `gaitcast args…` in `dir`, asserts that it succeeded, and returns what it showed.
fn ok_shown(args: &[&str], dir: &Path) -> String {
    let o = gaitcast(args, dir);
    assert!(o.status.success(), "gaitcast {args:?}: {}", shown(&o, dir));
    shown(&o, dir)
}

/// Seeded data, the tiny experiment run, and the filters for what changes between runs.
fn workspace() -> (tempfile::TempDir, insta::Settings) {
    let dir = tempfile::tempdir().expect("temp dir");
    common::synth(dir.path(), 3, 1);
    std::fs::create_dir_all(dir.path().join("experiments")).expect("mkdir");
    std::fs::write(dir.path().join("experiments/tiny.yaml"), TINY).expect("write spec");
    ok_shown(&["run", "experiments/tiny.yaml"], dir.path());

    let mut settings = insta::Settings::clone_current();
    settings.set_prepend_module_to_snapshot(false);
    // A run id hashes the code version with the config and the data.
    // (The placeholder keeps the id's 16 characters, so that table columns stay aligned.)
    settings.add_filter(r"\b[0-9a-f]{16}\b", "[run id: 16 hex]");
    // A crate's version, with a pre-release or `git describe` suffix if any.
    settings.add_filter(
        r"(gaitcast(?:-[a-z]+)?) \d+\.\d+\.\d+(?:-[0-9A-Za-z.-]+)?(?:\+[0-9A-Za-z.-]+)?",
        "$1 [version]",
    );
    (dir, settings)
}

#[test]
fn cli_output_snapshots() {
    let (dir, settings) = workspace();
    let dir = dir.path();
    settings.bind(|| {
        insta::assert_snapshot!(
            "data_describe",
            ok_shown(&["data", "describe", "data/synthetic"], dir)
        );
        insta::assert_snapshot!("check_done", ok_shown(&["check", "experiments/tiny.yaml"], dir));
        insta::assert_snapshot!(
            "query_auroc_table",
            ok_shown(
                &[
                    "query",
                    "SELECT model, \"user\", round(value, 3) AS auroc FROM experiment_metrics \
                     WHERE experiment = 'tiny' AND metric = 'auroc' AND class = 'macro' \
                     AND \"offset\" = 0 ORDER BY model, \"user\"",
                ],
                dir
            )
        );
        insta::assert_snapshot!(
            "query_runs_table",
            ok_shown(
                &[
                    "query",
                    "SELECT run_id, model, arch, fold, \"user\", seed, status FROM runs ORDER BY fold",
                ],
                dir
            )
        );
        insta::assert_snapshot!(
            "query_confusion_csv",
            ok_shown(
                &[
                    "query",
                    "SELECT truth, predicted, sum(count) AS n FROM confusion WHERE \"offset\" = 0 \
                     GROUP BY ALL ORDER BY ALL",
                    "--format",
                    "csv",
                ],
                dir
            )
        );
        insta::assert_snapshot!(
            "query_models_json",
            ok_shown(
                &[
                    "query",
                    "SELECT model, count(*) AS runs FROM experiment_runs JOIN runs USING (run_id) \
                     GROUP BY model",
                    "--format",
                    "json",
                ],
                dir
            )
        );
        // Wrong queries: DuckDB's message, a non-zero exit, and nothing changed.
        let o = gaitcast(&["query", "SELECT nonsense FROM (SELECT 1 AS one)"], dir);
        assert!(!o.status.success());
        insta::assert_snapshot!("query_unknown_column", shown(&o, dir));
        let o = gaitcast(&["query", "SELEC 1"], dir);
        assert!(!o.status.success());
        insta::assert_snapshot!("query_syntax_error", shown(&o, dir));
        let o = gaitcast(&["query", "DELETE FROM runs"], dir);
        assert!(!o.status.success());
        insta::assert_snapshot!("query_write_refused", shown(&o, dir));
    });
}
