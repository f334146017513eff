//! `gaitcast query` cannot read the lab's secrets or anything else outside the registry:
//! DuckDB's external access is off except below the registry root, and locked.

mod common;

use common::{fails, ok, synth};

#[test]
fn sql_reads_the_registry_and_nothing_outside_it() {
    let work = tempfile::tempdir().expect("tempdir");
    let dir = work.path();
    synth(dir, 3, 0);
    std::fs::write(dir.join("forests.yaml"), common::forest_spec("forests")).expect("spec");
    ok(&["run", "forests.yaml"], dir);
    ok(&["keys", "generate"], dir);
    let key = std::fs::read(dir.join("keys/lab.key")).expect("the lab's secret key");

    let registry = dir.join("registry");
    let inside = format!(
        "SELECT count(*) AS n FROM read_parquet('{}/runs/*/metrics.parquet')",
        registry.display()
    );
    let n = ok(&["query", &inside, "--format", "csv"], dir);
    assert!(
        n.lines()
            .last()
            .is_some_and(|v| v.parse::<u64>().is_ok_and(|v| v > 0)),
        "{n}"
    );

    let secret = dir.join("keys/lab.key");
    for sql in [
        "SELECT content FROM read_text('keys/lab.key')".to_string(),
        format!("SELECT content FROM read_blob('{}')", secret.display()),
        format!(
            "SELECT content FROM read_text('{}/../keys/lab.key')",
            registry.display()
        ),
        "SELECT * FROM read_csv('/etc/passwd')".to_string(),
        "SELECT * FROM glob('/etc/*')".to_string(),
        "SELECT * FROM read_text('/proc/self/environ')".to_string(),
    ] {
        let text = fails(&["query", &sql], dir);
        assert!(
            text.contains("Permission Error") && text.contains("disabled by configuration"),
            "{sql}: {text}"
        );
        let secret_text = String::from_utf8_lossy(&key);
        let secret_text = secret_text.trim();
        assert!(
            secret_text.len() < 8 || !text.contains(secret_text),
            "{sql} leaked the key"
        );
    }
    // The configuration cannot be switched back from SQL.
    let text = fails(
        &[
            "query",
            "SELECT * FROM query('SET enable_external_access = true')",
        ],
        dir,
    );
    assert!(!text.is_empty());
    let text = fails(
        &[
            "query",
            "SELECT current_setting('enable_external_access') AS on FROM (SET lock_configuration = false)",
        ],
        dir,
    );
    assert!(!text.is_empty());
    let on = ok(
        &[
            "query",
            "SELECT current_setting('enable_external_access') AS on",
            "--format",
            "csv",
        ],
        dir,
    );
    assert_eq!(on, "on\nfalse\n");
    assert_eq!(
        std::fs::read(dir.join("keys/lab.key")).expect("key"),
        key,
        "nothing changed"
    );
}
