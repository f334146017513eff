//! The catalog's tables and the statements that fill them.
//!
//! Everything in these tables can be recomputed from files under the registry root: runs, their
//! parameters and models from `runs/<id>/run.json` and `runs/<id>/model/`, experiments from the
//! spec copies under `experiments/`, deployments from `deployments.jsonl`. That is what makes
//! [`crate::Registry::rebuild`] possible.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use duckdb::{Connection, params};
use gaitcast_layout::RegistryLayout;
use serde::{Deserialize, Serialize};

use crate::error::{RegistryError, Result};
use crate::record::{self, RunRecord};

/// The schema version this build writes; a catalog with another one must be rebuilt.
pub(crate) const SCHEMA_VERSION: u32 = 1;

/// The catalog's file name inside the registry root ([`RegistryLayout::DB_FILE`]).
pub const DB_FILE: &str = RegistryLayout::DB_FILE;
/// The folder of run folders inside the registry root ([`RegistryLayout::RUNS_DIR`]).
pub const RUNS_DIR: &str = RegistryLayout::RUNS_DIR;
/// The folder of experiment spec copies inside the registry root
/// ([`RegistryLayout::EXPERIMENTS_DIR`]).
pub const EXPERIMENTS_DIR: &str = RegistryLayout::EXPERIMENTS_DIR;
/// The append-only deployment log inside the registry root
/// ([`RegistryLayout::DEPLOYMENT_LOG`]).
pub const DEPLOYMENT_LOG: &str = RegistryLayout::DEPLOYMENT_LOG;

const SCHEMA: &str = r#"
CREATE TABLE IF NOT EXISTS gaitcast_meta (
    "key" VARCHAR PRIMARY KEY,
    "value" VARCHAR NOT NULL
);
CREATE TABLE IF NOT EXISTS experiments (
    name VARCHAR PRIMARY KEY,
    spec_path VARCHAR,
    spec_yaml VARCHAR,
    added_at TIMESTAMPTZ
);
CREATE TABLE IF NOT EXISTS experiment_runs (
    experiment VARCHAR NOT NULL,
    run_id VARCHAR NOT NULL,
    PRIMARY KEY (experiment, run_id)
);
CREATE TABLE IF NOT EXISTS runs (
    run_id VARCHAR PRIMARY KEY,
    experiment VARCHAR NOT NULL,
    model VARCHAR NOT NULL,
    arch VARCHAR NOT NULL,
    protocol VARCHAR NOT NULL,
    fold VARCHAR,
    "user" VARCHAR,
    seed BIGINT,
    arm VARCHAR,
    "day" BIGINT,
    params VARCHAR,
    dataset VARCHAR,
    dataset_fingerprint VARCHAR,
    code_version VARCHAR,
    status VARCHAR NOT NULL,
    error VARCHAR,
    started_at TIMESTAMPTZ,
    finished_at TIMESTAMPTZ,
    wall_s DOUBLE,
    path VARCHAR NOT NULL
);
CREATE TABLE IF NOT EXISTS run_params (
    run_id VARCHAR NOT NULL,
    "key" VARCHAR NOT NULL,
    "value" VARCHAR,
    number DOUBLE
);
CREATE TABLE IF NOT EXISTS models (
    model_id VARCHAR PRIMARY KEY,
    run_id VARCHAR NOT NULL,
    experiment VARCHAR,
    model VARCHAR,
    arch VARCHAR,
    path VARCHAR NOT NULL,
    created_at TIMESTAMPTZ
);
CREATE TABLE IF NOT EXISTS deployments (
    id BIGINT PRIMARY KEY,
    suit VARCHAR NOT NULL,
    model_id VARCHAR NOT NULL,
    published_at TIMESTAMPTZ NOT NULL,
    outcome VARCHAR NOT NULL,
    detail VARCHAR
);
"#;

/// Maps a DuckDB error on the registry's own statements.
pub(crate) fn db_error(
    path: &Path,
    what: impl Into<String>,
) -> impl FnOnce(duckdb::Error) -> RegistryError {
    let path = path.to_path_buf();
    let what = what.into();
    move |error| RegistryError::Db {
        path,
        what,
        message: error.to_string(),
    }
}

/// Creates the tables where missing and checks (or stamps) the schema version.
pub(crate) fn ensure_schema(conn: &Connection, db: &Path) -> Result<()> {
    conn.execute_batch(SCHEMA)
        .map_err(db_error(db, "create the catalog tables"))?;
    let found = stored_version(conn, db)?;
    match found {
        None => {
            conn.execute(
                "INSERT INTO gaitcast_meta VALUES ('schema_version', ?)",
                params![SCHEMA_VERSION.to_string()],
            )
            .map_err(db_error(db, "stamp the schema version"))?;
            Ok(())
        }
        Some(found) => check_version(db, found),
    }
}

/// The schema version stored in the catalog, if any.
pub(crate) fn stored_version(conn: &Connection, db: &Path) -> Result<Option<String>> {
    let mut statement = conn
        .prepare("SELECT \"value\" FROM gaitcast_meta WHERE \"key\" = 'schema_version'")
        .map_err(db_error(db, "read the schema version"))?;
    let mut rows = statement
        .query([])
        .map_err(db_error(db, "read the schema version"))?;
    match rows
        .next()
        .map_err(db_error(db, "read the schema version"))?
    {
        Some(row) => Ok(Some(
            row.get::<_, String>(0)
                .map_err(db_error(db, "read the schema version"))?,
        )),
        None => Ok(None),
    }
}

/// Fails unless `found` is this build's schema version.
pub(crate) fn check_version(db: &Path, found: String) -> Result<()> {
    if found == SCHEMA_VERSION.to_string() {
        Ok(())
    } else {
        Err(RegistryError::SchemaVersion {
            path: db.to_path_buf(),
            found,
            expected: SCHEMA_VERSION,
        })
    }
}

/// Writes one run (its row, its flattened parameters, its model) into the catalog, replacing
/// what was there for its id. `dir` is the run folder.
pub(crate) fn upsert_run(conn: &Connection, db: &Path, dir: &Path, run: &RunRecord) -> Result<()> {
    let what = format!("index run {}", dir.display());
    let relative = format!("{RUNS_DIR}/{}", run.run_id);
    let params_json = if run.params.is_null() {
        None
    } else {
        Some(run.params.to_string())
    };
    let seed = run.seed.and_then(|seed| i64::try_from(seed).ok());
    // Checked with TRY_CAST first: a failed statement would abort the whole transaction (a
    // rebuild's included), where a bad run should only be skipped.
    for (field, stamp) in [
        ("started_at", &run.started_at),
        ("finished_at", &run.finished_at),
    ] {
        let Some(stamp) = stamp else { continue };
        let parses: bool = conn
            .query_row(
                "SELECT TRY_CAST(? AS TIMESTAMPTZ) IS NOT NULL",
                params![stamp],
                |row| row.get(0),
            )
            .map_err(db_error(db, what.clone()))?;
        if !parses {
            return Err(RegistryError::InvalidRun {
                path: dir.join(record::RUN_JSON),
                reason: format!("{field} {stamp:?} is not an RFC 3339 timestamp"),
            });
        }
    }
    conn.execute(
        "INSERT OR IGNORE INTO experiments (name) VALUES (?)",
        params![run.experiment],
    )
    .map_err(db_error(db, what.clone()))?;
    conn.execute(
        "INSERT OR REPLACE INTO runs VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, \
         CAST(? AS TIMESTAMPTZ), CAST(? AS TIMESTAMPTZ), ?, ?)",
        params![
            run.run_id,
            run.experiment,
            run.model,
            run.arch,
            run.protocol,
            run.fold,
            run.user,
            seed,
            run.arm.map(|arm| arm.name()),
            run.day,
            params_json,
            run.dataset,
            run.dataset_fingerprint,
            run.code_version,
            run.status.as_str(),
            run.error,
            run.started_at,
            run.finished_at,
            run.wall_s,
            relative,
        ],
    )
    .map_err(|error| RegistryError::InvalidRun {
        path: dir.join(record::RUN_JSON),
        reason: format!("the catalog refused it: {error}"),
    })?;
    conn.execute(
        "DELETE FROM run_params WHERE run_id = ?",
        params![run.run_id],
    )
    .map_err(db_error(db, what.clone()))?;
    for (key, value, number) in record::flatten_params(&run.params) {
        conn.execute(
            "INSERT INTO run_params VALUES (?, ?, ?, ?)",
            params![run.run_id, key, value, number],
        )
        .map_err(db_error(db, what.clone()))?;
    }
    conn.execute("DELETE FROM models WHERE run_id = ?", params![run.run_id])
        .map_err(db_error(db, what.clone()))?;
    if dir.join("model").is_dir() {
        conn.execute(
            "INSERT OR REPLACE INTO models VALUES (?, ?, ?, ?, ?, ?, CAST(? AS TIMESTAMPTZ))",
            params![
                run.run_id,
                run.run_id,
                run.experiment,
                run.model,
                run.arch,
                format!("{relative}/model"),
                run.finished_at,
            ],
        )
        .map_err(db_error(db, what))?;
    }
    Ok(())
}

/// The side file kept beside an experiment's spec copy, so a rebuild restores where the spec
/// came from and when it was added.
#[derive(Debug, Serialize, Deserialize)]
pub(crate) struct ExperimentSidecar {
    pub(crate) name: String,
    pub(crate) spec_path: Option<String>,
    pub(crate) added_at: Option<String>,
    /// The runs the experiment plans. A run is identified by its content, so two experiments
    /// that ask for the same computation share it; this list says which runs are whose.
    #[serde(default)]
    pub(crate) runs: Vec<String>,
}

/// Replaces the run list of an experiment.
pub(crate) fn set_experiment_runs(
    conn: &Connection,
    db: &Path,
    name: &str,
    runs: &[String],
) -> Result<()> {
    conn.execute(
        "DELETE FROM experiment_runs WHERE experiment = ?",
        params![name],
    )
    .map_err(db_error(
        db,
        format!("clear the runs of experiment {name:?}"),
    ))?;
    for id in runs {
        conn.execute(
            "INSERT OR REPLACE INTO experiment_runs VALUES (?, ?)",
            params![name, id],
        )
        .map_err(db_error(
            db,
            format!("link run {id} to experiment {name:?}"),
        ))?;
    }
    Ok(())
}

/// Inserts or replaces an experiment row.
pub(crate) fn upsert_experiment(
    conn: &Connection,
    db: &Path,
    name: &str,
    spec_path: Option<&str>,
    yaml: Option<&str>,
    added_at: Option<&str>,
) -> Result<()> {
    conn.execute(
        "INSERT OR REPLACE INTO experiments VALUES (?, ?, ?, CAST(? AS TIMESTAMPTZ))",
        params![name, spec_path, yaml, added_at],
    )
    .map_err(db_error(db, format!("add experiment {name:?}")))?;
    Ok(())
}

/// One line of the deployment log, and one row of `deployments`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Deployment {
    /// The deployment's number, in the order they were recorded.
    pub id: i64,
    /// The suit (device) it was published to.
    pub suit: String,
    /// The model published (a `models.model_id`).
    pub model_id: String,
    /// When it was recorded (RFC 3339, UTC).
    pub published_at: String,
    /// What happened (the bridge's word: published, acked, rejected, rolled-back, …).
    pub outcome: String,
    /// Anything more the bridge had to say.
    pub detail: Option<String>,
}

/// Inserts a deployment row.
pub(crate) fn insert_deployment(
    conn: &Connection,
    db: &Path,
    deployment: &Deployment,
) -> Result<()> {
    conn.execute(
        "INSERT INTO deployments VALUES (?, ?, ?, CAST(? AS TIMESTAMPTZ), ?, ?)",
        params![
            deployment.id,
            deployment.suit,
            deployment.model_id,
            deployment.published_at,
            deployment.outcome,
            deployment.detail,
        ],
    )
    .map_err(db_error(
        db,
        format!(
            "record deployment {} to {:?}",
            deployment.id, deployment.suit
        ),
    ))?;
    Ok(())
}

/// Indexes the log's deployments that the table lacks (appended while the catalog was busy);
/// returns how many.
pub(crate) fn sync_deployments(conn: &Connection, db: &Path, root: &Path) -> Result<usize> {
    let log = read_deployment_log(&RegistryLayout::new(root).deployment_log())?;
    if log.is_empty() {
        return Ok(0);
    }
    let mut known = std::collections::BTreeSet::new();
    let mut statement = conn
        .prepare("SELECT id FROM deployments")
        .map_err(db_error(db, "list deployments"))?;
    let ids = statement
        .query_map([], |row| row.get::<_, i64>(0))
        .map_err(db_error(db, "list deployments"))?;
    for id in ids {
        known.insert(id.map_err(db_error(db, "list deployments"))?);
    }
    let mut added = 0;
    for deployment in log.iter().filter(|d| !known.contains(&d.id)) {
        insert_deployment(conn, db, deployment)?;
        added += 1;
    }
    Ok(added)
}

/// Reads the deployment log; a missing log is an empty one.
pub(crate) fn read_deployment_log(path: &Path) -> Result<Vec<Deployment>> {
    let text = match std::fs::read_to_string(path) {
        Ok(text) => text,
        Err(error) if error.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(source) => {
            return Err(RegistryError::Io {
                path: path.to_path_buf(),
                what: "read the deployment log",
                source,
            });
        }
    };
    // A last line without its newline is an append cut by a crash: that deployment was never
    // durably recorded (the append fsyncs the whole line), so it is dropped, with a word. Any
    // other line that does not parse is an error naming it.
    let torn_tail = !text.is_empty() && !text.ends_with('\n');
    let count = text.lines().count();
    let mut out = Vec::new();
    for (index, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        match serde_json::from_str(line) {
            Ok(deployment) => out.push(deployment),
            Err(_) if torn_tail && index + 1 == count => {
                eprintln!(
                    "warning: {}: line {} was cut mid-write (no newline) and is ignored",
                    path.display(),
                    index + 1
                );
            }
            Err(source) => {
                return Err(RegistryError::DeploymentLog {
                    path: path.to_path_buf(),
                    line: index + 1,
                    source,
                });
            }
        }
    }
    Ok(out)
}

/// The complete run folders under `<root>/runs`, sorted by name: every folder whose name does not
/// start with a dot (those are still being written).
pub(crate) fn run_folders(root: &Path) -> Result<Vec<PathBuf>> {
    let runs = RegistryLayout::new(root).runs();
    let entries = match std::fs::read_dir(&runs) {
        Ok(entries) => entries,
        Err(error) if error.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(source) => {
            return Err(RegistryError::Io {
                path: runs,
                what: "list the run folders",
                source,
            });
        }
    };
    let mut folders = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|source| RegistryError::Io {
            path: runs.clone(),
            what: "list the run folders",
            source,
        })?;
        let name = entry.file_name();
        let complete = name.to_str().is_some_and(|name| !name.starts_with('.'));
        if complete && entry.path().is_dir() {
            folders.push(entry.path());
        }
    }
    folders.sort();
    Ok(folders)
}

/// The ids of the runs that are done: the complete folders under `<root>/runs` whose `run.json`
/// reads and says `done`. This is the one meaning of *done* (what a resumed sweep must not
/// recompute); it reads the files, not the catalog, so it answers while another process holds
/// the catalog and counts a folder that was renamed into place but never indexed. A missing or
/// unreadable `runs/` folder has no done run.
pub fn done_runs(layout: &RegistryLayout) -> BTreeSet<String> {
    run_folders(layout.root())
        .unwrap_or_default()
        .into_iter()
        .filter_map(|dir| RunRecord::read(&dir).ok())
        .filter(|run| run.status == record::RunStatus::Done)
        .map(|run| run.run_id)
        .collect()
}
