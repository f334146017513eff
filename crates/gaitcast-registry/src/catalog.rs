//! The catalog's tables and the statements that fill them.
//!
//! Everything in these tables can be recomputed from files under the registry root: runs, their
//! parameters and models from `runs/<id>/run.json` and `runs/<id>/model/`, experiments from the
//! spec copies under `experiments/`, deployments from `deployments.jsonl`. That is what makes
//! [`crate::Registry::rebuild`] possible.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use duckdb::{Connection, ToSql, params};
use gaitcast_layout::RegistryLayout;
use serde::{Deserialize, Serialize};

use crate::error::{RegistryError, Result};
use crate::record::{self, RunRecord};
use crate::views;

pub(crate) use crate::meta::{read_meta, read_meta_value, set_meta, set_or_clear_meta};

/// The schema version this build writes; a catalog with another one must be rebuilt, except
/// [`LEGACY_SCHEMA_VERSION`], which is upgraded.
pub(crate) const SCHEMA_VERSION: u32 = 2;

/// The schema before the result kinds were ingested into tables: each was a view globbing the
/// run folders' files. A writable open upgrades it (the tables filled from the files); a
/// read-only open answers from temporary views of that kind.
pub(crate) const LEGACY_SCHEMA_VERSION: u32 = 1;

/// What [`ensure_schema`] found in the catalog.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum SchemaState {
    /// No schema version yet: a new catalog (or one whose first fill was interrupted).
    Fresh,
    /// Schema 1, upgraded to tables that are still empty.
    Legacy,
    /// This build's schema.
    Current,
}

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

pub(crate) const SCHEMA: &str = r#"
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
CREATE TABLE IF NOT EXISTS experiment_versions (
    experiment VARCHAR NOT NULL,
    version BIGINT NOT NULL,
    spec_sha256 VARCHAR NOT NULL,
    recorded_at TIMESTAMPTZ,
    spec_path VARCHAR,
    spec_yaml VARCHAR NOT NULL,
    PRIMARY KEY (experiment, version)
);
CREATE TABLE IF NOT EXISTS declarations (
    experiment VARCHAR NOT NULL,
    "number" BIGINT NOT NULL,
    declared_at TIMESTAMPTZ NOT NULL,
    spec_sha256 VARCHAR NOT NULL,
    note VARCHAR,
    PRIMARY KEY (experiment, "number")
);
CREATE TABLE IF NOT EXISTS declared_claims (
    experiment VARCHAR NOT NULL,
    "number" BIGINT NOT NULL,
    declared_at TIMESTAMPTZ NOT NULL,
    claim VARCHAR NOT NULL,
    kind VARCHAR NOT NULL,
    models VARCHAR[] NOT NULL,
    recipe_sha256 VARCHAR NOT NULL
);
CREATE TABLE IF NOT EXISTS experiment_claims (
    experiment VARCHAR NOT NULL,
    claim VARCHAR NOT NULL,
    kind VARCHAR NOT NULL,
    models VARCHAR[] NOT NULL,
    recipe_sha256 VARCHAR NOT NULL,
    runs VARCHAR[] NOT NULL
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
CREATE TABLE IF NOT EXISTS run_system (
    run_id VARCHAR PRIMARY KEY,
    host VARCHAR,
    pid BIGINT,
    cores BIGINT,
    threads BIGINT,
    cpu_s DOUBLE,
    thread_cpu_s DOUBLE,
    peak_rss_mb DOUBLE,
    shared_runs BIGINT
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
CREATE TABLE IF NOT EXISTS ingested (
    folder VARCHAR PRIMARY KEY,
    signature VARCHAR NOT NULL
);
CREATE TABLE IF NOT EXISTS model_aliases (
    id BIGINT PRIMARY KEY,
    alias VARCHAR NOT NULL,
    model_id VARCHAR NOT NULL,
    set_at TIMESTAMPTZ NOT NULL,
    note VARCHAR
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

/// Creates the tables where missing and says what the catalog held: a fresh catalog (and one
/// of schema 1, whose views over the files are dropped here) gets the result tables, empty, for
/// the caller to fill and then stamp ([`finish_schema`]). A catalog of this schema whose column
/// contract differs from this build's gets the missing columns and its views again.
pub(crate) fn ensure_schema(conn: &Connection, db: &Path) -> Result<SchemaState> {
    conn.execute_batch(SCHEMA)
        .map_err(db_error(db, "create the catalog tables"))?;
    conn.execute_batch(crate::sums::TABLE_SQL)
        .map_err(db_error(db, "create the metric sums"))?;
    let meta = read_meta(conn, db)?;
    let state = match meta.schema_version.as_deref() {
        None => SchemaState::Fresh,
        Some(found) if found == LEGACY_SCHEMA_VERSION.to_string() => {
            drop_legacy_views(conn, db)?;
            SchemaState::Legacy
        }
        Some(found) => {
            check_version(db, found.to_owned())?;
            if meta.contract.as_deref() != Some(views::contract_fingerprint().as_str()) {
                add_missing_columns(conn, db)?;
                conn.execute_batch(&views::joined_views_sql())
                    .map_err(db_error(
                        db,
                        "write the views again for a new column contract",
                    ))?;
                set_meta(conn, db, "contract", &views::contract_fingerprint())?;
            }
            if read_meta_value(conn, db, crate::sums::FILLED_KEY)?.is_none() {
                crate::sums::refill(conn, db)?;
            }
            return Ok(SchemaState::Current);
        }
    };
    let mut tables = String::new();
    for kind in views::ingested_kinds() {
        tables.push_str(&views::table_sql(kind));
    }
    conn.execute_batch(&tables)
        .map_err(db_error(db, "create the result tables"))?;
    Ok(state)
}

/// Writes the views over a filled catalog and stamps its schema version, contract and root:
/// the last step of a fresh catalog, an upgrade, a rebuild and a snapshot.
pub(crate) fn finish_schema(
    conn: &Connection,
    db: &Path,
    root: &Path,
    predictions_live: bool,
) -> Result<()> {
    let sql = format!(
        "{}{}",
        views::joined_views_sql(),
        views::predictions_views_sql(root, predictions_live, false)
    );
    conn.execute_batch(&sql)
        .map_err(db_error(db, "write the views"))?;
    set_meta(conn, db, "contract", &views::contract_fingerprint())?;
    set_meta(conn, db, "views_root", &root.to_string_lossy())?;
    set_meta(
        conn,
        db,
        "predictions_live",
        if predictions_live { "1" } else { "0" },
    )?;
    set_meta(conn, db, "schema_version", &SCHEMA_VERSION.to_string())
}

/// Points the stored `predictions` view (and `run_predictions`) at `root`, reading files or
/// not, and records it.
pub(crate) fn store_predictions_views(
    conn: &Connection,
    db: &Path,
    root: &Path,
    live: bool,
) -> Result<()> {
    conn.execute_batch(&views::predictions_views_sql(root, live, false))
        .map_err(db_error(db, "write the predictions view"))?;
    set_meta(conn, db, "views_root", &root.to_string_lossy())?;
    set_meta(conn, db, "predictions_live", if live { "1" } else { "0" })
}

/// Drops the views a schema-1 catalog kept under the names the result tables take (and the
/// joined views over them): only objects that are views, so an interrupted upgrade resumes.
fn drop_legacy_views(conn: &Connection, db: &Path) -> Result<()> {
    let what = "drop the views of schema 1";
    let mut statement = conn
        .prepare("SELECT view_name FROM duckdb_views() WHERE NOT temporary AND NOT internal")
        .map_err(db_error(db, what))?;
    let stored: BTreeSet<String> = statement
        .query_map([], |row| row.get::<_, String>(0))
        .map_err(db_error(db, what))?
        .collect::<duckdb::Result<_>>()
        .map_err(db_error(db, what))?;
    let mut sql = String::new();
    let names = views::JOINED_VIEWS
        .iter()
        .map(|(name, _)| *name)
        .chain(views::PARQUET_KINDS.iter().map(|kind| kind.name));
    for name in names.filter(|name| stored.contains(*name)) {
        sql.push_str(&format!("DROP VIEW {};\n", views::ident(name)));
    }
    conn.execute_batch(&sql).map_err(db_error(db, what))
}

/// Adds to each result table the contract's columns it lacks (a column added to [`crate::rows`]
/// since the catalog was made); its old rows read NULL there, as their files would.
fn add_missing_columns(conn: &Connection, db: &Path) -> Result<()> {
    let what = "add the contract's new columns";
    for kind in views::ingested_kinds() {
        let mut statement = conn
            .prepare(
                "SELECT column_name FROM duckdb_columns() WHERE table_name = ? AND NOT internal",
            )
            .map_err(db_error(db, what))?;
        let present: BTreeSet<String> = statement
            .query_map(params![kind.name], |row| row.get::<_, String>(0))
            .map_err(db_error(db, what))?
            .collect::<duckdb::Result<_>>()
            .map_err(db_error(db, what))?;
        if present.is_empty() {
            conn.execute_batch(&views::table_sql(kind))
                .map_err(db_error(db, what))?;
            continue;
        }
        for column in kind.columns.iter().filter(|c| !present.contains(c.name)) {
            conn.execute_batch(&format!(
                "ALTER TABLE {} ADD COLUMN {} {}",
                views::ident(kind.name),
                views::ident(column.name),
                column.ty.sql()
            ))
            .map_err(db_error(db, what))?;
        }
    }
    Ok(())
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

/// One run's values as the catalog stores them: the row of `runs` (in the table's column order,
/// timestamps as their RFC 3339 text for the statement or staging table to cast) and the row of
/// `models`. [`upsert_run`] and [`insert_runs_bulk`] write exactly these, so a rebuilt catalog
/// holds what indexing run by run would have.
struct RunValues<'a> {
    run: &'a RunRecord,
    relative: String,
    params_json: Option<String>,
    seed: Option<i64>,
    arm: Option<&'static str>,
    status: &'static str,
    model_path: String,
}

impl<'a> RunValues<'a> {
    fn new(run: &'a RunRecord) -> Self {
        let relative = format!("{RUNS_DIR}/{}", run.run_id);
        Self {
            run,
            model_path: format!("{relative}/model"),
            relative,
            params_json: (!run.params.is_null()).then(|| run.params.to_string()),
            // A seed beyond i64 is stored as NULL rather than wrapped.
            seed: run.seed.and_then(|seed| i64::try_from(seed).ok()),
            arm: run.arm.map(|arm| arm.name()),
            status: run.status.as_str(),
        }
    }

    /// The row of `runs`.
    fn run_row(&self) -> [&dyn ToSql; 20] {
        let run = self.run;
        [
            &run.run_id,
            &run.experiment,
            &run.model,
            &run.arch,
            &run.protocol,
            &run.fold,
            &run.user,
            &self.seed,
            &self.arm,
            &run.day,
            &self.params_json,
            &run.dataset,
            &run.dataset_fingerprint,
            &run.code_version,
            &self.status,
            &run.error,
            &run.started_at,
            &run.finished_at,
            &run.wall_s,
            &self.relative,
        ]
    }

    /// The row of `run_system`, for a run that recorded it.
    fn system_row(&self) -> Option<[&dyn ToSql; 9]> {
        let system = self.run.system.as_ref()?;
        Some([
            &self.run.run_id,
            &system.host,
            &system.pid,
            &system.cores,
            &system.threads,
            &system.cpu_s,
            &system.thread_cpu_s,
            &system.peak_rss_mb,
            &system.shared_runs,
        ])
    }

    /// The row of `models`, for a run folder with a `model/` folder.
    fn model_row(&self) -> [&dyn ToSql; 7] {
        let run = self.run;
        [
            &run.run_id,
            &run.run_id,
            &run.experiment,
            &run.model,
            &run.arch,
            &self.model_path,
            &run.finished_at,
        ]
    }
}

/// Writes one run (its row, its flattened parameters, its model) into the catalog, replacing
/// what was there for its id. `dir` is the run folder.
pub(crate) fn upsert_run(conn: &Connection, db: &Path, dir: &Path, run: &RunRecord) -> Result<()> {
    let what = format!("index run {}", dir.display());
    // Checked with TRY_CAST first: a failed statement would abort the whole transaction (a
    // rebuild's included), where a bad run should only be skipped.
    for (field, stamp) in [
        ("started_at", &run.started_at),
        ("finished_at", &run.finished_at),
    ] {
        let Some(stamp) = stamp else { continue };
        if !timestamp_parses(conn, db, stamp)? {
            return Err(bad_timestamp(dir, field, stamp));
        }
    }
    let values = RunValues::new(run);
    // A run the catalog never held has no parameters or model to delete: those deletes scan
    // their tables (no index on `run_id`), which would make a new run's indexing grow with
    // the history. The look-up is the primary key's.
    let known: bool = conn
        .query_row(
            "SELECT count(*) > 0 FROM runs WHERE run_id = ?",
            params![run.run_id],
            |row| row.get(0),
        )
        .map_err(db_error(db, what.clone()))?;
    conn.execute(
        "INSERT OR IGNORE INTO experiments (name) VALUES (?)",
        params![run.experiment],
    )
    .map_err(db_error(db, what.clone()))?;
    conn.execute(
        "INSERT OR REPLACE INTO runs VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, \
         CAST(? AS TIMESTAMPTZ), CAST(? AS TIMESTAMPTZ), ?, ?)",
        &values.run_row()[..],
    )
    .map_err(|error| RegistryError::InvalidRun {
        path: dir.join(record::RUN_JSON),
        reason: format!("the catalog refused it: {error}"),
    })?;
    if known {
        conn.execute(
            "DELETE FROM run_params WHERE run_id = ?",
            params![run.run_id],
        )
        .map_err(db_error(db, what.clone()))?;
    }
    for (key, value, number) in record::flatten_params(&run.params) {
        conn.execute(
            "INSERT INTO run_params VALUES (?, ?, ?, ?)",
            params![run.run_id, key, value, number],
        )
        .map_err(db_error(db, what.clone()))?;
    }
    conn.execute(
        "DELETE FROM run_system WHERE run_id = ?",
        params![run.run_id],
    )
    .map_err(db_error(db, what.clone()))?;
    if let Some(row) = values.system_row() {
        conn.execute(
            "INSERT INTO run_system VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
            &row[..],
        )
        .map_err(db_error(db, what.clone()))?;
    }
    if known {
        conn.execute("DELETE FROM models WHERE run_id = ?", params![run.run_id])
            .map_err(db_error(db, what.clone()))?;
    }
    if dir.join(RegistryLayout::RUN_MODEL_DIR).is_dir() {
        conn.execute(
            "INSERT OR REPLACE INTO models VALUES (?, ?, ?, ?, ?, ?, CAST(? AS TIMESTAMPTZ))",
            &values.model_row()[..],
        )
        .map_err(db_error(db, what))?;
    }
    Ok(())
}

/// Whether DuckDB reads `stamp` as a `TIMESTAMPTZ` (the cast the tables' columns make).
fn timestamp_parses(conn: &Connection, db: &Path, stamp: &str) -> Result<bool> {
    conn.query_row(
        "SELECT TRY_CAST(? AS TIMESTAMPTZ) IS NOT NULL",
        params![stamp],
        |row| row.get(0),
    )
    .map_err(db_error(db, "check a run's timestamps"))
}

fn bad_timestamp(dir: &Path, field: &str, stamp: &str) -> RegistryError {
    RegistryError::InvalidRun {
        path: dir.join(record::RUN_JSON),
        reason: format!("{field} {stamp:?} is not an RFC 3339 timestamp"),
    }
}

/// Removes a run's row, parameters and model from the catalog.
pub(crate) fn forget_run(conn: &Connection, db: &Path, run_id: &str) -> Result<()> {
    for table in ["run_params", "run_system", "models", "runs"] {
        conn.execute(&format!("DELETE FROM {table} WHERE run_id = ?"), [run_id])
            .map_err(db_error(db, format!("forget the run {run_id}")))?;
    }
    Ok(())
}

/// Writes many runs at once into a fresh catalog (a rebuild, a snapshot): what [`upsert_run`]
/// does for one, through DuckDB's appender into staging tables (the tables' columns, the
/// timestamps as text) and a few set statements, so that a rebuild's cost is not thousands of
/// statements per thousand runs. A run with a timestamp that is not RFC 3339 is returned with
/// its error instead, as [`upsert_run`] would refuse it; the rest are written.
pub(crate) fn insert_runs_bulk(
    conn: &Connection,
    db: &Path,
    runs: &[(PathBuf, RunRecord)],
) -> Result<Vec<(PathBuf, RegistryError)>> {
    let what = "index the runs in bulk";
    conn.execute_batch(
        "CREATE OR REPLACE TABLE gaitcast_stage_runs AS SELECT * REPLACE \
         (CAST(started_at AS VARCHAR) AS started_at, CAST(finished_at AS VARCHAR) AS finished_at) \
         FROM runs LIMIT 0;
         CREATE OR REPLACE TABLE gaitcast_stage_params AS SELECT * FROM run_params LIMIT 0;
         CREATE OR REPLACE TABLE gaitcast_stage_system AS SELECT * FROM run_system LIMIT 0;
         CREATE OR REPLACE TABLE gaitcast_stage_models AS SELECT * REPLACE \
         (CAST(created_at AS VARCHAR) AS created_at) FROM models LIMIT 0;",
    )
    .map_err(db_error(db, what))?;
    {
        let mut stage = conn
            .appender("gaitcast_stage_runs")
            .map_err(db_error(db, what))?;
        let mut params_stage = conn
            .appender("gaitcast_stage_params")
            .map_err(db_error(db, what))?;
        let mut models_stage = conn
            .appender("gaitcast_stage_models")
            .map_err(db_error(db, what))?;
        let mut system_stage = conn
            .appender("gaitcast_stage_system")
            .map_err(db_error(db, what))?;
        for (dir, run) in runs {
            let values = RunValues::new(run);
            stage
                .append_row(&values.run_row()[..])
                .map_err(db_error(db, what))?;
            for (key, value, number) in record::flatten_params(&run.params) {
                params_stage
                    .append_row(params![run.run_id, key, value, number])
                    .map_err(db_error(db, what))?;
            }
            if let Some(row) = values.system_row() {
                system_stage
                    .append_row(&row[..])
                    .map_err(db_error(db, what))?;
            }
            if dir.join(RegistryLayout::RUN_MODEL_DIR).is_dir() {
                models_stage
                    .append_row(&values.model_row()[..])
                    .map_err(db_error(db, what))?;
            }
        }
        for appender in [
            &mut stage,
            &mut params_stage,
            &mut models_stage,
            &mut system_stage,
        ] {
            appender.flush().map_err(db_error(db, what))?;
        }
    }
    // The timestamps that do not parse, as `upsert_run` checks them one by one.
    let mut refused = Vec::new();
    {
        let mut statement = conn
            .prepare(
                "SELECT run_id, started_at, finished_at FROM gaitcast_stage_runs \
                 WHERE (started_at IS NOT NULL AND TRY_CAST(started_at AS TIMESTAMPTZ) IS NULL) \
                 OR (finished_at IS NOT NULL AND TRY_CAST(finished_at AS TIMESTAMPTZ) IS NULL)",
            )
            .map_err(db_error(db, what))?;
        let bad = statement
            .query_map([], |row| {
                Ok((
                    row.get::<_, String>(0)?,
                    row.get::<_, Option<String>>(1)?,
                    row.get::<_, Option<String>>(2)?,
                ))
            })
            .map_err(db_error(db, what))?
            .collect::<duckdb::Result<Vec<_>>>()
            .map_err(db_error(db, what))?;
        for (run_id, started, finished) in bad {
            let Some((dir, _)) = runs.iter().find(|(_, run)| run.run_id == run_id) else {
                continue;
            };
            let mut reason = None;
            for (field, stamp) in [("started_at", started), ("finished_at", finished)] {
                if let Some(stamp) = stamp
                    && reason.is_none()
                    && !timestamp_parses(conn, db, &stamp)?
                {
                    reason = Some(bad_timestamp(dir, field, &stamp));
                }
            }
            conn.execute(
                "DELETE FROM gaitcast_stage_runs WHERE run_id = ?",
                params![run_id],
            )
            .map_err(db_error(db, what))?;
            let error = reason.unwrap_or_else(|| RegistryError::InvalidRun {
                path: dir.join(record::RUN_JSON),
                reason: "a timestamp the catalog cannot read".to_owned(),
            });
            refused.push((dir.clone(), error));
        }
    }
    conn.execute_batch(
        "INSERT OR IGNORE INTO experiments (name) SELECT DISTINCT experiment FROM gaitcast_stage_runs;
         INSERT INTO runs SELECT * REPLACE (CAST(started_at AS TIMESTAMPTZ) AS started_at, \
         CAST(finished_at AS TIMESTAMPTZ) AS finished_at) FROM gaitcast_stage_runs;
         INSERT INTO run_params SELECT * FROM gaitcast_stage_params \
         WHERE run_id IN (SELECT run_id FROM gaitcast_stage_runs);
         INSERT INTO models SELECT * REPLACE (CAST(created_at AS TIMESTAMPTZ) AS created_at) \
         FROM gaitcast_stage_models WHERE run_id IN (SELECT run_id FROM gaitcast_stage_runs);
         INSERT INTO run_system SELECT * FROM gaitcast_stage_system \
         WHERE run_id IN (SELECT run_id FROM gaitcast_stage_runs);
         DROP TABLE gaitcast_stage_runs; DROP TABLE gaitcast_stage_params; \
         DROP TABLE gaitcast_stage_models; DROP TABLE gaitcast_stage_system;",
    )
    .map_err(db_error(db, what))?;
    Ok(refused)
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
    // Through the appender: a sweep lists thousands of runs, and one statement each made
    // adding an experiment cost seconds. A run listed twice is linked once.
    let unique: BTreeSet<&String> = runs.iter().collect();
    let what = || format!("link the runs of experiment {name:?}");
    let mut appender = conn
        .appender("experiment_runs")
        .map_err(db_error(db, what()))?;
    for id in unique {
        appender
            .append_row(params![name, id])
            .map_err(db_error(db, what()))?;
    }
    appender.flush().map_err(db_error(db, what()))
}

/// Inserts one version of an experiment's history (never replaced: the key is new).
pub(crate) fn insert_experiment_version(
    conn: &Connection,
    db: &Path,
    v: &crate::history::ExperimentVersion,
) -> Result<()> {
    conn.execute(
        "INSERT OR IGNORE INTO experiment_versions VALUES (?, ?, ?, CAST(? AS TIMESTAMPTZ), ?, ?)",
        params![
            v.experiment,
            v.version,
            v.spec_sha256,
            v.recorded_at,
            v.spec_path,
            v.spec_yaml
        ],
    )
    .map_err(db_error(
        db,
        format!("record version {} of {:?}", v.version, v.experiment),
    ))?;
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

/// The complete run folders under `<root>/runs`, sorted by name: every folder whose name does not
/// start with a dot (those are still being written).
pub(crate) fn run_folders(root: &Path) -> Result<Vec<PathBuf>> {
    crate::ingest::complete_folders(root, RUNS_DIR)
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
