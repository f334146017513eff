//! Filling the catalog: indexing run folders, adding experiments, loading everything the files
//! hold (rebuilds and snapshots), and writing the views for the files present now.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use duckdb::Connection;

use crate::catalog::{self, ExperimentSidecar, RUNS_DIR, db_error};
use crate::error::{RegistryError, Result};
use crate::ids::ExperimentName;
use crate::open::{Access, Registry};
use crate::query::text;
use crate::record::RunRecord;
use crate::views::{self, JOINED_VIEWS, PARQUET_KINDS};
use gaitcast_layout::RegistryLayout;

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

impl Registry {
    /// Indexes one complete run folder `<root>/runs/<run-id>`: reads its `run.json`, replaces
    /// the run's row, parameters and model (when `model/` exists), and adds the experiment's
    /// name if the catalog does not know it yet. Returns the run's record.
    pub fn index_run(&mut self, dir: impl AsRef<Path>) -> Result<RunRecord> {
        self.writable("index a run")?;
        let dir = self.run_folder(dir.as_ref())?;
        let record = RunRecord::read(&dir)?;
        quarantine_if_damaged(&dir, &record.run_id)?;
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
        let name = ExperimentName::new(name)?;
        let name = name.as_str();
        let spec_path = spec_path.as_ref().to_string_lossy().into_owned();
        let added_at = gaitcast_layout::now_rfc3339();
        let folder = RegistryLayout::new(&self.root).experiments();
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
        gaitcast_layout::fs::write_atomic(&folder.join(format!("{name}.yaml")), yaml.as_bytes())?;
        gaitcast_layout::fs::write_atomic(
            &folder.join(format!("{name}.json")),
            sidecar.as_bytes(),
        )?;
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

    /// Writes the views again for the Parquet files present now: for a writer that added a
    /// folder of a new kind (a suit evaluation) outside a run.
    pub fn refresh_views(&mut self) -> Result<()> {
        self.write_views()
    }

    /// Writes every view for the root's present location and the Parquet files present now.
    pub(crate) fn write_views(&mut self) -> Result<()> {
        let live = PARQUET_KINDS
            .each_ref()
            .map(|kind| views::any_file(&self.root, kind));
        // A reader reuses the views the last writer stored when they read this root's files
        // for exactly the kinds that have files: creating a view binds it, which reads the
        // footer of every file it globs, so rebuilding them made every read-only open cost
        // grow with the number of runs.
        if self.access == Access::ReadOnly && self.stored_views_fit(&live) {
            self.live = live;
            return Ok(());
        }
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
        if let Err(error) = self.conn.execute_batch(&sql) {
            // DuckDB reads every file's footer to build a view: one torn file fails them all.
            // Find the damaged runs, move them aside (said on stderr), forget them, and try once
            // more; a failure then is the real error.
            let moved = self.quarantine_damaged_runs()?;
            if moved.is_empty() {
                return Err(db_error(&self.db, "write the views")(error));
            }
            return self.write_views();
        }
        self.live = live;
        Ok(())
    }

    /// True when the catalog's stored views exist and each Parquet view reads this root's
    /// files exactly for the kinds in `live` (a moved registry, or a kind whose first file
    /// appeared since, does not fit).
    fn stored_views_fit(&self, live: &[bool]) -> bool {
        let Ok(mut statement) = self.conn.prepare(
            "SELECT view_name, sql FROM duckdb_views() WHERE NOT temporary AND NOT internal",
        ) else {
            return false;
        };
        let Ok(rows) = statement.query_map([], |row| {
            Ok((row.get::<_, String>(0)?, row.get::<_, String>(1)?))
        }) else {
            return false;
        };
        let stored: std::collections::BTreeMap<String, String> = rows.flatten().collect();
        let kinds_fit = PARQUET_KINDS.iter().zip(live).all(|(kind, &has_files)| {
            stored.get(kind.name).is_some_and(|sql| {
                let body = views::parquet_view_body(&self.root, kind, has_files);
                match body.split_once("read_parquet(") {
                    // The glob literal of this root and kind.
                    Some((_, files)) => sql.contains(files.split(',').next().unwrap_or(files)),
                    None => !sql.contains("read_parquet"),
                }
            })
        });
        kinds_fit
            && JOINED_VIEWS
                .iter()
                .all(|(name, _)| stored.contains_key(*name))
    }

    /// Checks every complete run folder's Parquet files; each damaged run is moved aside
    /// ([`RegistryError::DamagedRun`], said on stderr) and, in a writable catalog, removed from
    /// its tables so that nothing lists a run whose results are gone. Returns the moved ids.
    fn quarantine_damaged_runs(&mut self) -> Result<Vec<String>> {
        let mut moved = Vec::new();
        for dir in catalog::run_folders(&self.root)? {
            let run_id = dir
                .file_name()
                .and_then(|n| n.to_str())
                .unwrap_or_default()
                .to_string();
            match quarantine_if_damaged(&dir, &run_id) {
                Ok(()) => {}
                Err(error @ RegistryError::DamagedRun { .. }) => {
                    eprintln!("registry: {error}");
                    moved.push(run_id);
                }
                Err(error) => return Err(error),
            }
        }
        if self.access != Access::ReadOnly {
            for run_id in &moved {
                for table in ["run_params", "models", "runs"] {
                    self.conn
                        .execute(&format!("DELETE FROM {table} WHERE run_id = ?"), [run_id])
                        .map_err(db_error(
                            &self.db,
                            format!("forget the damaged run {run_id}"),
                        ))?;
                }
            }
        }
        Ok(moved)
    }

    /// Checks that `dir` is a complete run folder of this registry and returns it absolute.
    fn run_folder(&self, dir: &Path) -> Result<PathBuf> {
        let dir = dir.canonicalize().map_err(|source| RegistryError::Io {
            path: dir.to_path_buf(),
            what: "find the run folder",
            source,
        })?;
        let runs = RegistryLayout::new(&self.root).runs();
        if dir.parent() != Some(runs.as_path()) {
            return Err(RegistryError::InvalidRun {
                path: dir.clone(),
                reason: format!(
                    "not a run folder of the registry (expected it in {})",
                    runs.display()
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
}

/// Loads everything the files under `root` hold into a fresh catalog, in one transaction.
pub(crate) fn load_all(conn: &Connection, db: &Path, root: &Path) -> Result<IndexReport> {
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
    for deployment in catalog::read_deployment_log(&RegistryLayout::new(root).deployment_log())? {
        catalog::insert_deployment(&tx, db, &deployment)?;
        report.deployments += 1;
    }
    tx.commit()
        .map_err(db_error(db, "commit the loaded catalog"))?;
    Ok(report)
}

/// Indexes one run folder as part of a bulk load: a folder that breaks the contract is
/// reported in `report` and skipped; only a catalog failure is an error.
/// Checks that every Parquet file of a complete run folder reads (its footer and metadata);
/// a damaged one moves the whole folder aside to `runs/.damaged-<id>-<pid>` (a dot-name: no
/// view reads it, no plan counts it done) and is an error that says so.
pub(crate) fn quarantine_if_damaged(dir: &Path, run_id: &str) -> Result<()> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Ok(());
    };
    for entry in entries.flatten() {
        let file = entry.path();
        if file.extension().and_then(|e| e.to_str()) != Some("parquet") {
            continue;
        }
        let checked = std::fs::File::open(&file)
            .map_err(|e| e.to_string())
            .and_then(|f| {
                parquet::file::reader::SerializedFileReader::new(f)
                    .map(|_| ())
                    .map_err(|e| e.to_string())
            });
        if let Err(detail) = checked {
            let aside = dir.with_file_name(format!(".damaged-{run_id}-{}", std::process::id()));
            std::fs::rename(dir, &aside).map_err(|source| RegistryError::Io {
                path: dir.to_path_buf(),
                what: "move a damaged run aside",
                source,
            })?;
            return Err(RegistryError::DamagedRun {
                run_id: run_id.to_string(),
                file,
                detail,
                aside,
            });
        }
    }
    Ok(())
}

fn index_into(conn: &Connection, db: &Path, dir: PathBuf, report: &mut IndexReport) -> Result<()> {
    let indexed = RunRecord::read(&dir).and_then(|record| {
        quarantine_if_damaged(&dir, &record.run_id)?;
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
    let folder = RegistryLayout::new(root).experiments();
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
