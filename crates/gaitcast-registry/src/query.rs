//! Reading the catalog: user SQL (read-only, rolled back), and typed look-ups of experiments,
//! runs and models with parameterised statements.

use std::collections::BTreeSet;
use std::path::PathBuf;

use duckdb::{Connection, ToSql};

use crate::catalog::db_error;
use crate::error::{RegistryError, Result};
use crate::ids::{ExperimentName, IdArg, ModelId, RunId};
use crate::open::Registry;
use crate::record::{Arm, RunRecord, RunStatus, RunSystem};
use crate::result::{QueryResult, Value};
use gaitcast_layout::RegistryLayout;

/// A run as the catalog knows it: its `run.json` and where its folder is now.
#[derive(Clone, Debug, PartialEq)]
pub struct RunEntry {
    /// The run's description (timestamps normalised to RFC 3339 in UTC).
    pub record: RunRecord,
    /// The run folder, absolute, under this registry's root.
    pub dir: PathBuf,
}

/// A trained model kept in a run folder's `model/`.
#[derive(Clone, Debug, PartialEq)]
pub struct ModelEntry {
    /// The model's id (the id of the run that trained it).
    pub model_id: ModelId,
    /// The run that trained it.
    pub run_id: RunId,
    /// The experiment that first computed its run (`models.experiment`); a run shared with
    /// other experiments is theirs too (`experiment_runs`).
    pub experiment: ExperimentName,
    /// The model's name in the spec.
    pub model: String,
    /// The architecture.
    pub arch: String,
    /// The artifact folder, absolute.
    pub dir: PathBuf,
    /// When its run finished (RFC 3339, UTC).
    pub created_at: Option<String>,
}

/// An experiment in the catalog.
#[derive(Clone, Debug, PartialEq)]
pub struct Experiment {
    /// Its name.
    pub name: String,
    /// Where its spec was read from when it was added; `None` for an experiment known only
    /// from its runs.
    pub spec_path: Option<String>,
    /// The spec's text as added.
    pub spec_yaml: Option<String>,
    /// When it was added (RFC 3339, UTC).
    pub added_at: Option<String>,
}

impl Registry {
    /// One experiment, if the catalog knows it.
    pub fn experiment(&self, name: impl IdArg<ExperimentName>) -> Result<Option<Experiment>> {
        let name = name.into_id()?;
        let result = self.select(
            "SELECT name, spec_path, spec_yaml, added_at FROM experiments WHERE name = ?",
            &[&name],
            "read an experiment",
        )?;
        Ok(result.rows.into_iter().next().map(|row| Experiment {
            name: text(&row[0]).unwrap_or_default(),
            spec_path: text(&row[1]),
            spec_yaml: text(&row[2]),
            added_at: text(&row[3]),
        }))
    }

    /// Every recorded version of an experiment's spec, oldest first, from its append-only
    /// history file (the `experiment_versions` table is its copy).
    pub fn experiment_versions(
        &self,
        name: impl IdArg<ExperimentName>,
    ) -> Result<Vec<crate::history::ExperimentVersion>> {
        let name = name.into_id()?;
        crate::history::read(&RegistryLayout::new(&self.root).experiment_history(name.as_str()))
    }

    /// Runs one read-only SQL statement (`SELECT`, `WITH`, `FROM`, `DESCRIBE`, `SHOW`,
    /// `SUMMARIZE`) and returns its result.
    ///
    /// The statement is parsed by DuckDB's `query()` table function, which accepts exactly one
    /// `SELECT`-like statement, and runs inside a transaction that is always rolled back, so a
    /// user query cannot change the catalog (`DELETE FROM runs`, `DROP VIEW metrics` and
    /// `COMMIT; …` are refused). A failing query returns DuckDB's message.
    pub fn query(&self, sql: &str) -> Result<QueryResult> {
        let statement = sql
            .trim()
            .trim_end_matches(|c: char| c == ';' || c.is_whitespace());
        // The statement is bound as a parameter of `query()`, never spliced into SQL text.
        let wrapped = "SELECT * FROM query(?)";
        let refused = |message: String| RegistryError::Query {
            sql: sql.to_owned(),
            message,
        };
        let tx = self
            .conn
            .unchecked_transaction()
            .map_err(|error| refused(error.to_string()))?;
        let result = collect(&tx, wrapped, &[&statement]).map_err(|error| {
            let mut message = error.to_string();
            // DuckDB's "LINE 1: …" excerpt would quote the wrapper, and its caret would point
            // into it rather than into the user's text.
            if let Some(at) = message.find("\n\nLINE ") {
                message.truncate(at);
            }
            if message.contains("Expected a single SELECT statement") {
                refused(format!(
                    "{message} (the registry answers one read-only statement: SELECT, WITH, \
                     FROM, DESCRIBE, SHOW or SUMMARIZE)"
                ))
            } else {
                refused(message)
            }
        });
        // Whatever the statement did, none of it stays.
        let rolled_back = tx
            .rollback()
            .map_err(db_error(&self.db, "roll back a user query"));
        let result = result?;
        rolled_back?;
        Ok(result)
    }

    /// Runs one read-only statement written by code, with `?` placeholders bound to `params`
    /// in order (text; DuckDB casts where the column wants another type): the way a caller
    /// (the report) puts an experiment's or a model's name into its SQL without quoting it.
    ///
    /// Like [`Registry::query`] it runs in a transaction that is always rolled back, and DuckDB
    /// prepares one statement only; errors carry DuckDB's message and the SQL.
    pub fn query_with(&self, sql: &str, params: &[&str]) -> Result<QueryResult> {
        let refused = |message: String| RegistryError::Query {
            sql: sql.to_owned(),
            message,
        };
        let params: Vec<&dyn ToSql> = params.iter().map(|p| p as &dyn ToSql).collect();
        let tx = self
            .conn
            .unchecked_transaction()
            .map_err(|error| refused(error.to_string()))?;
        let result = collect(&tx, sql, &params).map_err(|error| refused(error.to_string()));
        let rolled_back = tx
            .rollback()
            .map_err(db_error(&self.db, "roll back a query"));
        let result = result?;
        rolled_back?;
        Ok(result)
    }

    /// The ids of the runs that are done: [`crate::done_runs`] on this registry's root, the
    /// one definition of *done* (read from the run folders, not the catalog, so a folder a
    /// crashed process renamed into place but never indexed counts too).
    pub fn done_run_ids(&self) -> Result<BTreeSet<String>> {
        Ok(crate::catalog::done_runs(
            &gaitcast_layout::RegistryLayout::new(&self.root),
        ))
    }

    /// The runs an experiment first computed (`runs.experiment`), ordered by id. A run it
    /// shares with an experiment that computed it earlier is listed under that one; the runs
    /// an experiment plans, shared or not, are in `experiment_runs`.
    pub fn runs_of(&self, experiment: impl IdArg<ExperimentName>) -> Result<Vec<RunEntry>> {
        let experiment = experiment.into_id()?;
        let sql = format!("{RUN_COLUMNS} WHERE experiment = ? ORDER BY run_id");
        let result = self.select(&sql, &[&experiment], "list an experiment's runs")?;
        result.rows.iter().map(|row| self.run_entry(row)).collect()
    }

    /// One run, if the catalog knows it.
    pub fn run(&self, run_id: impl IdArg<RunId>) -> Result<Option<RunEntry>> {
        let run_id = run_id.into_id()?;
        let sql = format!("{RUN_COLUMNS} WHERE run_id = ?");
        let result = self.select(&sql, &[&run_id], "read a run")?;
        result
            .rows
            .first()
            .map(|row| self.run_entry(row))
            .transpose()
    }

    /// One model, if the catalog knows it.
    pub fn model(&self, model_id: impl IdArg<ModelId>) -> Result<Option<ModelEntry>> {
        let model_id = model_id.into_id()?;
        let sql = format!("{MODEL_COLUMNS} WHERE m.model_id = ?");
        let result = self.select(&sql, &[&model_id], "read a model")?;
        result
            .rows
            .first()
            .map(|row| self.model_entry(row))
            .transpose()
    }

    /// The models whose rows `sql` (which starts with [`MODEL_COLUMNS`]) selects.
    pub(crate) fn models_where(
        &self,
        sql: &str,
        params: &[&dyn ToSql],
        what: &str,
    ) -> Result<Vec<ModelEntry>> {
        let result = self.select(sql, params, what)?;
        result
            .rows
            .iter()
            .map(|row| self.model_entry(row))
            .collect()
    }

    /// A `models` row (in [`MODEL_COLUMNS`] order) as an entry; a row without an artifact
    /// path is an error naming the model, never the registry root.
    fn model_entry(&self, row: &[Value]) -> Result<ModelEntry> {
        let bad = |message: String| RegistryError::Db {
            path: self.db.clone(),
            what: "read a model".to_owned(),
            message,
        };
        let id = text(&row[0]).ok_or_else(|| bad("a model without an id; rebuild it".into()))?;
        let model_id = ModelId::new(&id)?;
        let path = text(&row[5]).ok_or_else(|| RegistryError::NoModelPath {
            path: self.db.clone(),
            model_id: id.clone(),
        })?;
        let experiment = text(&row[2]).ok_or_else(|| {
            bad(format!(
                "model {id} without an experiment; rebuild the catalog"
            ))
        })?;
        Ok(ModelEntry {
            run_id: RunId::new(text(&row[1]).unwrap_or_else(|| id.clone()))?,
            model_id,
            experiment: ExperimentName::new(experiment)?,
            model: text(&row[3]).unwrap_or_default(),
            arch: text(&row[4]).unwrap_or_default(),
            dir: self.root.join(path),
            created_at: text(&row[6]),
        })
    }

    pub(crate) fn select(
        &self,
        sql: &str,
        params: &[&dyn ToSql],
        what: &str,
    ) -> Result<QueryResult> {
        collect(&self.conn, sql, params).map_err(db_error(&self.db, what))
    }

    fn run_entry(&self, row: &[Value]) -> Result<RunEntry> {
        let bad = |what: &str| RegistryError::Db {
            path: self.db.clone(),
            what: "read a run".to_owned(),
            message: format!("the catalog holds {what}; rebuild it"),
        };
        let status = match text(&row[14]).as_deref() {
            Some("done") => RunStatus::Done,
            Some("failed") => RunStatus::Failed,
            Some("stopped") => RunStatus::Stopped,
            other => return Err(bad(&format!("an unknown status {other:?}"))),
        };
        let arm = match text(&row[8]) {
            None => None,
            Some(arm) => Some(
                serde_json::from_value::<Arm>(serde_json::Value::String(arm.clone()))
                    .map_err(|_| bad(&format!("an unknown arm {arm:?}")))?,
            ),
        };
        let params = match text(&row[10]) {
            None => serde_json::Value::Null,
            Some(json) => {
                serde_json::from_str(&json).map_err(|_| bad("parameters that are not JSON"))?
            }
        };
        let record = RunRecord {
            run_id: text(&row[0]).unwrap_or_default(),
            experiment: text(&row[1]).unwrap_or_default(),
            model: text(&row[2]).unwrap_or_default(),
            arch: text(&row[3]).unwrap_or_default(),
            protocol: text(&row[4]).unwrap_or_default(),
            fold: text(&row[5]),
            user: text(&row[6]),
            seed: row[7].as_i64().and_then(|seed| u64::try_from(seed).ok()),
            arm,
            day: row[9].as_i64(),
            params,
            dataset: text(&row[11]),
            dataset_fingerprint: text(&row[12]),
            code_version: text(&row[13]),
            status,
            error: text(&row[15]),
            started_at: text(&row[16]),
            finished_at: text(&row[17]),
            wall_s: row[18].as_f64(),
            note: None,
            system: row[20].as_i64().is_some().then(|| RunSystem {
                host: text(&row[21]),
                pid: row[22].as_i64().and_then(|v| u32::try_from(v).ok()),
                cores: row[23].as_i64().and_then(|v| u32::try_from(v).ok()),
                threads: row[24].as_i64().and_then(|v| u32::try_from(v).ok()),
                cpu_s: row[25].as_f64(),
                thread_cpu_s: row[26].as_f64(),
                peak_rss_mb: row[27].as_f64(),
                shared_runs: row[28].as_i64().and_then(|v| u32::try_from(v).ok()),
            }),
        };
        let path = text(&row[19]).ok_or_else(|| bad("a run without a folder path"))?;
        Ok(RunEntry {
            record,
            dir: self.root.join(path),
        })
    }
}

/// The columns of a `runs` row and its `run_system` row (all NULL but the marker 20 when it has
/// none), in the order `run_entry` reads them.
const RUN_COLUMNS: &str = "SELECT run_id, experiment, model, arch, protocol, fold, \"user\", seed, \
    arm, \"day\", params, dataset, dataset_fingerprint, code_version, status, error, started_at, \
    finished_at, wall_s, path, CASE WHEN y.run_id IS NULL THEN NULL ELSE 1 END, y.host, y.pid, \
    y.cores, y.threads, y.cpu_s, y.thread_cpu_s, y.peak_rss_mb, y.shared_runs \
    FROM runs LEFT JOIN run_system AS y USING (run_id)";

/// The columns of a `models` row, in the order [`Registry::model`] reads them.
pub(crate) const MODEL_COLUMNS: &str = "SELECT m.model_id, m.run_id, m.experiment, m.model, m.arch, m.path, m.created_at \
     FROM models AS m";

pub(crate) fn text(value: &Value) -> Option<String> {
    match value {
        Value::Null => None,
        Value::Text(text) => Some(text.clone()),
        Value::Int(number) => Some(number.to_string()),
        Value::Float(number) => Some(number.to_string()),
        Value::Bool(flag) => Some(flag.to_string()),
    }
}

/// Runs one statement and collects its result as owned values.
fn collect(conn: &Connection, sql: &str, params: &[&dyn ToSql]) -> duckdb::Result<QueryResult> {
    let mut statement = conn.prepare(sql)?;
    let stream = statement.stream_arrow(params)?;
    let schema = stream.get_schema();
    let mut result = QueryResult {
        columns: schema
            .fields()
            .iter()
            .map(|field| field.name().clone())
            .collect(),
        rows: Vec::new(),
    };
    for batch in stream {
        result.push_batch(&batch?);
    }
    Ok(result)
}
