//! The [`Registry`] handle: opening a catalog (for writing, read-only, or as an in-memory
//! snapshot), indexing run folders, read-only user queries, and rebuilding from the files.

use std::collections::{BTreeMap, BTreeSet};
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use duckdb::{AccessMode, Config, Connection, ToSql};

use crate::catalog::{
    self, DB_FILE, DEPLOYMENT_LOG, Deployment, EXPERIMENTS_DIR, ExperimentSidecar, RUNS_DIR,
    db_error,
};
use crate::error::{RegistryError, Result};
use crate::record::{Arm, RUN_JSON, RunRecord, RunStatus};
use crate::result::{QueryResult, Value};
use crate::views::{self, JOINED_VIEWS, PARQUET_KINDS};

/// How a [`Registry`] holds its catalog.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Access {
    /// The one writing process: indexes runs, adds experiments, records deployments.
    ReadWrite,
    /// A reader of the catalog file; several may share it, but not with a writer.
    ReadOnly,
    /// An in-memory catalog built from the run folders, for reading while another process
    /// holds the file's write lock.
    Snapshot,
}

impl Access {
    fn describe(self) -> &'static str {
        match self {
            Self::ReadWrite => "open for writing",
            Self::ReadOnly => "read-only",
            Self::Snapshot => "an in-memory snapshot",
        }
    }
}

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
    pub model_id: String,
    /// The run that trained it.
    pub run_id: String,
    /// The experiment.
    pub experiment: String,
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

/// What [`Registry::record_deployment`] records.
#[derive(Clone, Copy, Debug)]
pub struct NewDeployment<'a> {
    /// The suit (device) name.
    pub suit: &'a str,
    /// The model published.
    pub model_id: &'a str,
    /// What happened.
    pub outcome: &'a str,
    /// Anything more to say.
    pub detail: Option<&'a str>,
}

/// A run folder that could not be indexed, and why.
#[derive(Debug)]
pub struct SkippedRun {
    /// The run folder.
    pub dir: PathBuf,
    /// Why it was skipped.
    pub error: RegistryError,
}

/// What a bulk index (or a rebuild) did.
#[derive(Debug, Default)]
pub struct IndexReport {
    /// The ids of the runs indexed, in folder order.
    pub indexed: Vec<String>,
    /// The run folders that could not be indexed.
    pub skipped: Vec<SkippedRun>,
    /// The experiments restored from their spec copies (rebuilds and snapshots only).
    pub experiments: usize,
    /// The deployments restored from the log (rebuilds and snapshots only).
    pub deployments: usize,
}

/// The registry: the DuckDB catalog under a root folder and the views over its run folders.
///
/// See the [crate documentation](crate) for the layout, the views and example queries.
pub struct Registry {
    // Declared before the guard so that DuckDB closes the file before the guard lets another
    // handle in this process open it.
    conn: Connection,
    root: PathBuf,
    db: PathBuf,
    access: Access,
    /// Which Parquet kinds had a file when the views were last written.
    live: [bool; views::PARQUET_KINDS.len()],
    _guard: Option<OpenGuard>,
}

impl std::fmt::Debug for Registry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Registry")
            .field("root", &self.root)
            .field("access", &self.access)
            .finish_non_exhaustive()
    }
}

impl Registry {
    /// Opens the registry under `root` for writing, creating the folder, the catalog file
    /// (`<root>/gaitcast.duckdb`) and its tables as needed, and writes the views for the root's
    /// present location.
    ///
    /// Fails with [`RegistryError::Locked`] when another process holds the catalog.
    pub fn open(root: impl AsRef<Path>) -> Result<Self> {
        let root = prepare_root(root.as_ref(), true)?;
        let db = root.join(DB_FILE);
        let guard = OpenGuard::acquire(&db, true)?;
        Self::open_inner(root, Access::ReadWrite, Some(guard))
    }

    /// Opens an existing catalog read-only: queries work, writes are refused. Several readers
    /// may share the file, but not with a writer. The views are made for this connection only,
    /// so a registry folder that was moved reads correctly.
    pub fn open_read_only(root: impl AsRef<Path>) -> Result<Self> {
        let root = prepare_root(root.as_ref(), false)?;
        let db = root.join(DB_FILE);
        if !db.is_file() {
            return Err(RegistryError::NoCatalog { path: db });
        }
        let guard = OpenGuard::acquire(&db, false)?;
        Self::open_inner(root, Access::ReadOnly, Some(guard))
    }

    /// Builds an in-memory catalog from the files under `root` alone (as [`Registry::rebuild`]
    /// would) without touching the catalog file: the way to query while another process holds
    /// its write lock. The snapshot refuses writes.
    pub fn snapshot(root: impl AsRef<Path>) -> Result<(Self, IndexReport)> {
        let root = prepare_root(root.as_ref(), false)?;
        let registry = Self::open_inner(root, Access::Snapshot, None)?;
        let report = load_all(&registry.conn, &registry.db, &registry.root)?;
        let mut registry = registry;
        registry.write_views()?;
        Ok((registry, report))
    }

    /// Recreates the catalog from the files under `root`: every complete `runs/*/run.json`, the
    /// experiment spec copies under `experiments/`, and the deployment log. The new catalog is
    /// built beside the old one and renamed over it, so a failed rebuild leaves the old one.
    ///
    /// Run folders that cannot be indexed are reported, not fatal. Fails with
    /// [`RegistryError::Locked`] while another process holds the catalog.
    pub fn rebuild(root: impl AsRef<Path>) -> Result<(Self, IndexReport)> {
        let root = prepare_root(root.as_ref(), true)?;
        let db = root.join(DB_FILE);
        let guard = OpenGuard::acquire(&db, true)?;
        // Hold the old catalog (and so its lock) while the new one is built; a catalog that
        // cannot be opened at all (corrupt, another version) is simply replaced.
        let old = if db.exists() {
            match Connection::open_with_flags(&db, config(Access::ReadWrite)?) {
                Ok(conn) => Some(conn),
                Err(error) => match open_error(&db, error) {
                    locked @ RegistryError::Locked { .. } => return Err(locked),
                    _ => None,
                },
            }
        } else {
            None
        };
        let fresh = root.join(format!(".{DB_FILE}.rebuild-{}", std::process::id()));
        remove_if_exists(&fresh)?;
        remove_if_exists(&wal_of(&fresh))?;
        let built = (|| -> Result<IndexReport> {
            let conn = Connection::open_with_flags(&fresh, config(Access::ReadWrite)?)
                .map_err(|error| open_error(&fresh, error))?;
            catalog::ensure_schema(&conn, &fresh)?;
            let report = load_all(&conn, &fresh, &root)?;
            conn.execute_batch("CHECKPOINT")
                .map_err(db_error(&fresh, "checkpoint the rebuilt catalog"))?;
            drop(conn);
            Ok(report)
        })();
        let report = match built {
            Ok(report) => report,
            Err(error) => {
                let _ = remove_if_exists(&fresh);
                let _ = remove_if_exists(&wal_of(&fresh));
                return Err(error);
            }
        };
        drop(old);
        // An old write-ahead log would be replayed onto the new file: it goes first.
        remove_if_exists(&wal_of(&db))?;
        std::fs::rename(&fresh, &db).map_err(|source| RegistryError::Io {
            path: db.clone(),
            what: "move the rebuilt catalog into place",
            source,
        })?;
        let registry = Self::open_inner(root, Access::ReadWrite, Some(guard))?;
        Ok((registry, report))
    }

    fn open_inner(root: PathBuf, access: Access, guard: Option<OpenGuard>) -> Result<Self> {
        let db = root.join(DB_FILE);
        let conn = match access {
            Access::Snapshot => Connection::open_in_memory_with_flags(config(access)?),
            Access::ReadWrite | Access::ReadOnly => {
                Connection::open_with_flags(&db, config(access)?)
            }
        }
        .map_err(|error| open_error(&db, error))?;
        match access {
            Access::ReadWrite | Access::Snapshot => catalog::ensure_schema(&conn, &db)?,
            Access::ReadOnly => match catalog::stored_version(&conn, &db)? {
                Some(found) => catalog::check_version(&db, found)?,
                None => {
                    return Err(RegistryError::SchemaVersion {
                        path: db,
                        found: "none".to_owned(),
                        expected: catalog::SCHEMA_VERSION,
                    });
                }
            },
        }
        let mut registry = Self {
            conn,
            root,
            db,
            access,
            live: [false; views::PARQUET_KINDS.len()],
            _guard: guard,
        };
        registry.write_views()?;
        Ok(registry)
    }

    /// The registry's root folder (absolute).
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The catalog file.
    pub fn db_path(&self) -> &Path {
        &self.db
    }

    /// How this handle holds the catalog.
    pub fn access(&self) -> Access {
        self.access
    }

    /// Indexes one complete run folder `<root>/runs/<run-id>`: reads its `run.json`, replaces
    /// the run's row, parameters and model (when `model/` exists), and adds the experiment's
    /// name if the catalog does not know it yet. Returns the run's record.
    pub fn index_run(&mut self, dir: impl AsRef<Path>) -> Result<RunRecord> {
        self.writable("index a run")?;
        let dir = self.run_folder(dir.as_ref())?;
        let record = RunRecord::read(&dir)?;
        let tx = self
            .conn
            .transaction()
            .map_err(db_error(&self.db, "begin indexing"))?;
        catalog::upsert_run(&tx, &self.db, &dir, &record)?;
        tx.commit()
            .map_err(db_error(&self.db, format!("commit run {}", record.run_id)))?;
        let brings_new_kind = PARQUET_KINDS.iter().zip(self.live).any(|(kind, live)| {
            !live && kind.dir == RUNS_DIR && dir.join(format!("{}.parquet", kind.name)).is_file()
        });
        if brings_new_kind {
            self.write_views()?;
        }
        Ok(record)
    }

    /// Indexes every complete run folder the catalog does not know yet: the way to catch up
    /// after a crash between a run's rename and its indexing, before planning a resume.
    pub fn index_new(&mut self) -> Result<IndexReport> {
        self.writable("index runs")?;
        let known = self.run_ids()?;
        let mut report = IndexReport::default();
        let tx = self
            .conn
            .transaction()
            .map_err(db_error(&self.db, "begin indexing"))?;
        for dir in catalog::run_folders(&self.root)? {
            let name = dir
                .file_name()
                .and_then(|name| name.to_str())
                .unwrap_or_default();
            if known.contains(name) {
                continue;
            }
            index_into(&tx, &self.db, dir, &mut report)?;
        }
        tx.commit()
            .map_err(db_error(&self.db, "commit the new runs"))?;
        self.write_views()?;
        Ok(report)
    }

    /// Adds (or replaces) an experiment: its row, and a copy of its spec under
    /// `<root>/experiments/<name>.yaml` (with a `<name>.json` side file saying where it came
    /// from) so that a rebuild restores it.
    pub fn add_experiment(
        &mut self,
        name: &str,
        spec_path: impl AsRef<Path>,
        yaml: &str,
    ) -> Result<()> {
        self.add_experiment_with_runs(name, spec_path, yaml, &[])
    }

    /// [`add_experiment`](Self::add_experiment), also recording the ids of the runs the
    /// experiment plans (table `experiment_runs`; kept in the side file for a rebuild). Runs
    /// are shared between experiments that ask for the same computation.
    pub fn add_experiment_with_runs(
        &mut self,
        name: &str,
        spec_path: impl AsRef<Path>,
        yaml: &str,
        runs: &[String],
    ) -> Result<()> {
        self.writable("add an experiment")?;
        check_name(name)?;
        let spec_path = spec_path.as_ref().to_string_lossy().into_owned();
        let added_at = gaitcast_layout::now_rfc3339();
        let folder = self.root.join(EXPERIMENTS_DIR);
        std::fs::create_dir_all(&folder).map_err(|source| RegistryError::Io {
            path: folder.clone(),
            what: "create the experiments folder",
            source,
        })?;
        let sidecar = ExperimentSidecar {
            name: name.to_owned(),
            spec_path: Some(spec_path.clone()),
            added_at: Some(added_at.clone()),
            runs: runs.to_vec(),
        };
        let sidecar = serde_json::to_string_pretty(&sidecar).unwrap_or_default();
        write_atomically(&folder.join(format!("{name}.yaml")), yaml.as_bytes())?;
        write_atomically(&folder.join(format!("{name}.json")), sidecar.as_bytes())?;
        catalog::upsert_experiment(
            &self.conn,
            &self.db,
            name,
            Some(&spec_path),
            Some(yaml),
            Some(&added_at),
        )?;
        catalog::set_experiment_runs(&self.conn, &self.db, name, runs)
    }

    /// One experiment, if the catalog knows it.
    pub fn experiment(&self, name: &str) -> Result<Option<Experiment>> {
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
        let wrapped = format!("SELECT * FROM query({})", views::sql_string(statement));
        let refused = |message: String| RegistryError::Query {
            sql: sql.to_owned(),
            message,
        };
        let tx = self
            .conn
            .unchecked_transaction()
            .map_err(|error| refused(error.to_string()))?;
        let result = collect(&tx, &wrapped, &[]).map_err(|error| {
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

    /// The ids of the runs that finished (`status = 'done'`) and whose folder is still there:
    /// what a resumed sweep must not recompute. Call [`Registry::index_new`] first to pick up
    /// folders a crashed process renamed into place but never indexed.
    pub fn done_run_ids(&self) -> Result<BTreeSet<String>> {
        let result = self.select(
            "SELECT run_id, path FROM runs WHERE status = 'done' ORDER BY run_id",
            &[],
            "list the finished runs",
        )?;
        Ok(result
            .rows
            .into_iter()
            .filter_map(|row| {
                let id = text(&row[0])?;
                let path = text(&row[1])?;
                self.root.join(path).join(RUN_JSON).is_file().then_some(id)
            })
            .collect())
    }

    /// The runs of one experiment, ordered by id.
    pub fn runs_of(&self, experiment: &str) -> Result<Vec<RunEntry>> {
        let sql = format!("{RUN_COLUMNS} WHERE experiment = ? ORDER BY run_id");
        let result = self.select(&sql, &[&experiment], "list an experiment's runs")?;
        result.rows.iter().map(|row| self.run_entry(row)).collect()
    }

    /// One run, if the catalog knows it.
    pub fn run(&self, run_id: &str) -> Result<Option<RunEntry>> {
        let sql = format!("{RUN_COLUMNS} WHERE run_id = ?");
        let result = self.select(&sql, &[&run_id], "read a run")?;
        result
            .rows
            .first()
            .map(|row| self.run_entry(row))
            .transpose()
    }

    /// One model, if the catalog knows it.
    pub fn model(&self, model_id: &str) -> Result<Option<ModelEntry>> {
        let result = self.select(
            "SELECT model_id, run_id, experiment, model, arch, path, created_at FROM models \
             WHERE model_id = ?",
            &[&model_id],
            "read a model",
        )?;
        Ok(result.rows.into_iter().next().map(|row| ModelEntry {
            model_id: text(&row[0]).unwrap_or_default(),
            run_id: text(&row[1]).unwrap_or_default(),
            experiment: text(&row[2]).unwrap_or_default(),
            model: text(&row[3]).unwrap_or_default(),
            arch: text(&row[4]).unwrap_or_default(),
            dir: self.root.join(text(&row[5]).unwrap_or_default()),
            created_at: text(&row[6]),
        }))
    }

    /// Records a deployment (for the suit bridge): appends it to `<root>/deployments.jsonl`,
    /// the record a rebuild restores from, then to the `deployments` table. Returns it with its
    /// id and time.
    pub fn record_deployment(&mut self, new: NewDeployment<'_>) -> Result<Deployment> {
        self.writable("record a deployment")?;
        let next = self.select(
            "SELECT coalesce(max(id), 0) + 1 FROM deployments",
            &[],
            "number a deployment",
        )?;
        let id = next
            .rows
            .first()
            .and_then(|row| row[0].as_i64())
            .unwrap_or(1);
        let deployment = Deployment {
            id,
            suit: new.suit.to_owned(),
            model_id: new.model_id.to_owned(),
            published_at: gaitcast_layout::now_rfc3339(),
            outcome: new.outcome.to_owned(),
            detail: new.detail.map(str::to_owned),
        };
        let log = self.root.join(DEPLOYMENT_LOG);
        let line = serde_json::to_string(&deployment).unwrap_or_default();
        let io = |source| RegistryError::Io {
            path: log.clone(),
            what: "append to the deployment log",
            source,
        };
        let mut file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&log)
            .map_err(io)?;
        file.write_all(format!("{line}\n").as_bytes()).map_err(io)?;
        file.sync_data().map_err(io)?;
        catalog::insert_deployment(&self.conn, &self.db, &deployment)?;
        Ok(deployment)
    }

    /// The deployments to one suit, oldest first.
    pub fn deployments_for(&self, suit: &str) -> Result<Vec<Deployment>> {
        let result = self.select(
            "SELECT id, suit, model_id, published_at, outcome, detail FROM deployments \
             WHERE suit = ? ORDER BY id",
            &[&suit],
            "list deployments",
        )?;
        Ok(result
            .rows
            .into_iter()
            .map(|row| Deployment {
                id: row[0].as_i64().unwrap_or_default(),
                suit: text(&row[1]).unwrap_or_default(),
                model_id: text(&row[2]).unwrap_or_default(),
                published_at: text(&row[3]).unwrap_or_default(),
                outcome: text(&row[4]).unwrap_or_default(),
                detail: text(&row[5]),
            })
            .collect())
    }

    /// Writes the views again for the Parquet files present now: for a writer that added a
    /// folder of a new kind (a suit evaluation) outside a run.
    pub fn refresh_views(&mut self) -> Result<()> {
        self.write_views()
    }

    /// Writes every view for the root's present location and the Parquet files present now.
    fn write_views(&mut self) -> Result<()> {
        let live = PARQUET_KINDS
            .each_ref()
            .map(|kind| views::any_file(&self.root, kind));
        // A read-only catalog cannot hold new views: they go to this connection's temporary
        // schema, which DuckDB searches first.
        let create = if self.access == Access::ReadOnly {
            "CREATE OR REPLACE TEMP VIEW"
        } else {
            "CREATE OR REPLACE VIEW"
        };
        let mut sql = String::new();
        for (kind, has_files) in PARQUET_KINDS.iter().zip(live) {
            let body = views::parquet_view_body(&self.root, kind, has_files);
            sql.push_str(&format!(
                "{create} {} AS {body};\n",
                views::ident(kind.name)
            ));
        }
        for (name, body) in JOINED_VIEWS {
            sql.push_str(&format!("{create} {} AS {body};\n", views::ident(name)));
        }
        self.conn
            .execute_batch(&sql)
            .map_err(db_error(&self.db, "write the views"))?;
        self.live = live;
        Ok(())
    }

    fn writable(&self, what: &str) -> Result<()> {
        if self.access == Access::ReadWrite {
            Ok(())
        } else {
            Err(RegistryError::ReadOnly {
                path: self.db.clone(),
                what: what.to_owned(),
                access: self.access.describe(),
            })
        }
    }

    /// Checks that `dir` is a complete run folder of this registry and returns it absolute.
    fn run_folder(&self, dir: &Path) -> Result<PathBuf> {
        let dir = dir.canonicalize().map_err(|source| RegistryError::Io {
            path: dir.to_path_buf(),
            what: "find the run folder",
            source,
        })?;
        if dir.parent() != Some(self.root.join(RUNS_DIR).as_path()) {
            return Err(RegistryError::InvalidRun {
                path: dir.clone(),
                reason: format!(
                    "not a run folder of the registry (expected it in {})",
                    self.root.join(RUNS_DIR).display()
                ),
            });
        }
        let name = dir
            .file_name()
            .and_then(|name| name.to_str())
            .unwrap_or_default();
        if name.starts_with('.') {
            return Err(RegistryError::InvalidRun {
                path: dir.clone(),
                reason: "the run is still being written (a dot folder); index it once it is \
                         renamed into place"
                    .to_owned(),
            });
        }
        Ok(dir)
    }

    fn run_ids(&self) -> Result<BTreeSet<String>> {
        let result = self.select("SELECT run_id FROM runs", &[], "list the runs")?;
        Ok(result.rows.iter().filter_map(|row| text(&row[0])).collect())
    }

    fn select(&self, sql: &str, params: &[&dyn ToSql], what: &str) -> Result<QueryResult> {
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
        };
        Ok(RunEntry {
            record,
            dir: self.root.join(text(&row[19]).unwrap_or_default()),
        })
    }
}

const RUN_COLUMNS: &str = "SELECT run_id, experiment, model, arch, protocol, fold, \"user\", seed, \
    arm, \"day\", params, dataset, dataset_fingerprint, code_version, status, error, started_at, \
    finished_at, wall_s, path FROM runs";

fn text(value: &Value) -> Option<String> {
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

/// Loads everything the files under `root` hold into a fresh catalog, in one transaction.
fn load_all(conn: &Connection, db: &Path, root: &Path) -> Result<IndexReport> {
    let mut report = IndexReport::default();
    let tx = conn
        .unchecked_transaction()
        .map_err(db_error(db, "begin loading"))?;
    for (name, yaml, sidecar) in experiment_copies(root)? {
        let spec_path = sidecar
            .as_ref()
            .and_then(|sidecar| sidecar.spec_path.as_deref());
        let added_at = sidecar
            .as_ref()
            .and_then(|sidecar| sidecar.added_at.as_deref());
        catalog::upsert_experiment(&tx, db, &name, spec_path, Some(&yaml), added_at)?;
        if let Some(sidecar) = &sidecar {
            catalog::set_experiment_runs(&tx, db, &name, &sidecar.runs)?;
        }
        report.experiments += 1;
    }
    for dir in catalog::run_folders(root)? {
        index_into(&tx, db, dir, &mut report)?;
    }
    for deployment in catalog::read_deployment_log(&root.join(DEPLOYMENT_LOG))? {
        catalog::insert_deployment(&tx, db, &deployment)?;
        report.deployments += 1;
    }
    tx.commit()
        .map_err(db_error(db, "commit the loaded catalog"))?;
    Ok(report)
}

/// Indexes one run folder as part of a bulk load: a folder that breaks the contract is
/// reported in `report` and skipped; only a catalog failure is an error.
fn index_into(conn: &Connection, db: &Path, dir: PathBuf, report: &mut IndexReport) -> Result<()> {
    let indexed = RunRecord::read(&dir).and_then(|record| {
        catalog::upsert_run(conn, db, &dir, &record)?;
        Ok(record.run_id)
    });
    match indexed {
        Ok(run_id) => report.indexed.push(run_id),
        Err(error @ RegistryError::Db { .. }) => return Err(error),
        Err(error) => report.skipped.push(SkippedRun { dir, error }),
    }
    Ok(())
}

/// The spec copies under `<root>/experiments/`: name, text and side file (if readable).
fn experiment_copies(root: &Path) -> Result<Vec<(String, String, Option<ExperimentSidecar>)>> {
    let folder = root.join(EXPERIMENTS_DIR);
    let entries = match std::fs::read_dir(&folder) {
        Ok(entries) => entries,
        Err(error) if error.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(source) => {
            return Err(RegistryError::Io {
                path: folder,
                what: "list the experiment copies",
                source,
            });
        }
    };
    let mut copies = BTreeMap::new();
    for entry in entries.flatten() {
        let path = entry.path();
        let Some(name) = path.file_name().and_then(|name| name.to_str()) else {
            continue;
        };
        let Some(stem) = name.strip_suffix(".yaml") else {
            continue;
        };
        if stem.starts_with('.') {
            continue;
        }
        let yaml = std::fs::read_to_string(&path).map_err(|source| RegistryError::Io {
            path: path.clone(),
            what: "read an experiment copy",
            source,
        })?;
        let sidecar = std::fs::read_to_string(folder.join(format!("{stem}.json")))
            .ok()
            .and_then(|text| serde_json::from_str::<ExperimentSidecar>(&text).ok());
        copies.insert(stem.to_owned(), (yaml, sidecar));
    }
    Ok(copies
        .into_iter()
        .map(|(name, (yaml, sidecar))| (name, yaml, sidecar))
        .collect())
}

fn check_name(name: &str) -> Result<()> {
    let refuse = |reason| {
        Err(RegistryError::InvalidName {
            name: name.to_owned(),
            reason,
        })
    };
    if name.is_empty() {
        refuse("it is empty")
    } else if name.starts_with('.') {
        refuse("it starts with a dot")
    } else if name.contains(['/', '\\', '\0']) {
        refuse("it contains a path separator or NUL")
    } else if name.len() > 200 {
        refuse("it is longer than 200 bytes")
    } else {
        Ok(())
    }
}

/// The DuckDB configuration: the access mode, and no extension downloads (the registry works
/// offline with the extensions built in).
fn config(access: Access) -> Result<Config> {
    let mode = match access {
        Access::ReadOnly => AccessMode::ReadOnly,
        Access::ReadWrite | Access::Snapshot => AccessMode::ReadWrite,
    };
    Config::default()
        .access_mode(mode)
        .and_then(|config| config.enable_autoload_extension(false))
        .map_err(|error| RegistryError::Db {
            path: PathBuf::from(DB_FILE),
            what: "configure DuckDB".to_owned(),
            message: error.to_string(),
        })
}

/// Turns DuckDB's failure to open a file into [`RegistryError::Locked`] when another process
/// holds it.
fn open_error(db: &Path, error: duckdb::Error) -> RegistryError {
    let message = error.to_string();
    if message.contains("Could not set lock") || message.contains("Conflicting lock") {
        RegistryError::Locked {
            path: db.to_path_buf(),
            detail: message,
        }
    } else {
        RegistryError::Db {
            path: db.to_path_buf(),
            what: "open the catalog".to_owned(),
            message,
        }
    }
}

/// The root as an absolute path, created (with `runs/`) when `create`.
fn prepare_root(root: &Path, create: bool) -> Result<PathBuf> {
    if create {
        let runs = root.join(RUNS_DIR);
        std::fs::create_dir_all(&runs).map_err(|source| RegistryError::Io {
            path: runs,
            what: "create the registry folder",
            source,
        })?;
    }
    root.canonicalize().map_err(|source| RegistryError::Io {
        path: root.to_path_buf(),
        what: "find the registry folder",
        source,
    })
}

fn wal_of(db: &Path) -> PathBuf {
    let mut name = db.as_os_str().to_owned();
    name.push(".wal");
    PathBuf::from(name)
}

fn remove_if_exists(path: &Path) -> Result<()> {
    match std::fs::remove_file(path) {
        Ok(()) => Ok(()),
        Err(error) if error.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(source) => Err(RegistryError::Io {
            path: path.to_path_buf(),
            what: "remove a stale file",
            source,
        }),
    }
}

/// Writes a file through a temporary name in the same folder, so a reader never sees half.
fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    let name = path
        .file_name()
        .map(|name| name.to_string_lossy().into_owned())
        .unwrap_or_default();
    let temporary = path.with_file_name(format!(".tmp-{name}-{}", std::process::id()));
    std::fs::write(&temporary, bytes)
        .and_then(|()| std::fs::rename(&temporary, path))
        .map_err(|source| {
            let _ = std::fs::remove_file(&temporary);
            RegistryError::Io {
                path: path.to_path_buf(),
                what: "write",
                source,
            }
        })
}

/// How this process holds each catalog file: DuckDB's file lock only keeps other processes
/// out, and two DuckDB instances on one file inside one process would corrupt it.
static OPEN: Mutex<BTreeMap<PathBuf, Held>> = Mutex::new(BTreeMap::new());

#[derive(Clone, Copy)]
enum Held {
    Writer,
    Readers(usize),
}

struct OpenGuard {
    db: PathBuf,
    writer: bool,
}

impl OpenGuard {
    fn acquire(db: &Path, writer: bool) -> Result<Self> {
        let mut open = OPEN
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        let held = open.get(db).copied();
        match (held, writer) {
            (None, true) => {
                open.insert(db.to_path_buf(), Held::Writer);
            }
            (None, false) => {
                open.insert(db.to_path_buf(), Held::Readers(1));
            }
            (Some(Held::Readers(count)), false) => {
                open.insert(db.to_path_buf(), Held::Readers(count + 1));
            }
            (Some(Held::Writer), _) => {
                return Err(RegistryError::AlreadyOpen {
                    path: db.to_path_buf(),
                    held: "for writing",
                });
            }
            (Some(Held::Readers(_)), true) => {
                return Err(RegistryError::AlreadyOpen {
                    path: db.to_path_buf(),
                    held: "read-only",
                });
            }
        }
        Ok(Self {
            db: db.to_path_buf(),
            writer,
        })
    }
}

impl Drop for OpenGuard {
    fn drop(&mut self) {
        let mut open = OPEN
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        match open.get(&self.db).copied() {
            Some(Held::Readers(count)) if !self.writer && count > 1 => {
                open.insert(self.db.clone(), Held::Readers(count - 1));
            }
            _ => {
                open.remove(&self.db);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn experiment_names_must_be_file_names() {
        assert!(check_name("paper-loso").is_ok());
        for bad in ["", ".hidden", "a/b", "a\\b"] {
            assert!(check_name(bad).is_err(), "{bad:?} refused");
        }
    }

    #[test]
    fn one_writer_per_file_per_process() {
        let db = PathBuf::from("/nonexistent/guard-test.duckdb");
        let writer = OpenGuard::acquire(&db, true).expect("first writer");
        assert!(matches!(
            OpenGuard::acquire(&db, false),
            Err(RegistryError::AlreadyOpen { .. })
        ));
        drop(writer);
        let first = OpenGuard::acquire(&db, false).expect("a reader");
        let second = OpenGuard::acquire(&db, false).expect("a second reader");
        assert!(
            OpenGuard::acquire(&db, true).is_err(),
            "no writer beside readers"
        );
        drop(first);
        assert!(OpenGuard::acquire(&db, true).is_err(), "one reader left");
        drop(second);
        assert!(OpenGuard::acquire(&db, true).is_ok(), "free again");
    }
}
