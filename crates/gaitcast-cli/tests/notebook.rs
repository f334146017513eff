//! The notebook recipe (`tests/notebook/headline.py`, docs/notebook.md): Python's DuckDB and
//! pandas read a registry's Parquet files while a writer holds its catalog, and reproduce the
//! headline's AUROC at the current time per model exactly as the registry computes it. Needs
//! `python3` with `duckdb` and `pandas`; without them it says so and checks nothing, unless
//! `GAITCAST_REQUIRE_PYTHON_DUCKDB` is set (CI sets it when it could install them).

mod common;

use std::path::Path;
use std::process::Command;

fn python_has_duckdb() -> bool {
    Command::new("python3")
        .args(["-c", "import duckdb, pandas"])
        .output()
        .is_ok_and(|o| o.status.success())
}

#[test]
fn the_notebook_recipe_reproduces_the_headline_while_the_catalog_is_held() {
    if !python_has_duckdb() {
        assert!(
            std::env::var("GAITCAST_REQUIRE_PYTHON_DUCKDB").is_err(),
            "GAITCAST_REQUIRE_PYTHON_DUCKDB is set and python3 cannot import duckdb and pandas"
        );
        eprintln!("notebook: python3 lacks duckdb or pandas; the recipe was not run");
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    common::run_spec(d, "nb-tiny", &common::tiny_spec("nb-tiny", None, 2, true));
    let registry = d.join("registry");
    // This process now holds the catalog for writing, as a `gaitcast run` would.
    let writer = gaitcast_registry::Registry::open(&registry).expect("the writer");
    let expected = writer
        .query(
            "SELECT model, avg(u), count(*) FROM (SELECT model, \"user\", avg(value) AS u \
             FROM experiment_metrics WHERE experiment = 'nb-tiny' AND metric = 'auroc' \
             AND class = 'macro' AND \"offset\" = 0 GROUP BY ALL) GROUP BY ALL ORDER BY 1",
        )
        .expect("the registry's figure");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/notebook/headline.py");
    let out = Command::new("python3")
        .arg(&script)
        .arg(&registry)
        .arg("nb-tiny")
        .output()
        .expect("python3 runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let got: Vec<(String, f64, i64)> = stdout
        .lines()
        .map(|l| {
            let f: Vec<&str> = l.split('\t').collect();
            (
                f[0].to_owned(),
                f[1].parse().expect("a number"),
                f[2].parse().expect("a count"),
            )
        })
        .collect();
    assert_eq!(got.len(), expected.rows.len(), "{stdout}");
    assert!(got.len() >= 2, "a network and a forest: {stdout}");
    for ((model, mean, users), row) in got.iter().zip(&expected.rows) {
        assert_eq!(Some(model.as_str()), row[0].as_str());
        let want = row[1].as_f64().expect("a mean");
        assert!((mean - want).abs() < 1e-12, "{model}: {mean} vs {want}");
        assert_eq!(Some(*users), row[2].as_i64());
    }
    drop(writer);
}
