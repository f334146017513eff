//! Filling the catalog: indexing run folders (their row, parameters and model, and their
//! result rows, [`crate::ingest`]), adding experiments, and loading everything the files hold
//! in bulk (rebuilds, snapshots, a fresh or upgraded catalog).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use duckdb::Connection;

use crate::catalog::{self, ExperimentSidecar, RUNS_DIR, db_error};
use crate::error::{RegistryError, Result};
use crate::ids::ExperimentName;
use crate::ingest::{self, IngestError};
use crate::open::{Access, Registry};
use crate::query::text;
use crate::record::RunRecord;
use crate::views;
use crate::warning::RegistryWarning;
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
    /// the run's row, parameters and model (when `model/` exists), copies the rows of its
    /// Parquet files into the result tables (replacing any it had), and adds the experiment's
    /// name if the catalog does not know it yet, in one transaction whose cost does not depend
    /// on how many runs the catalog holds. Returns the run's record. Once the rows appended
    /// since `metrics` was last sorted exceed a fifth of it, it is sorted again afterwards
    /// (a second transaction; see the crate's *Ingestion*).
    ///
    /// A run with a Parquet file that cannot be read is moved aside and forgotten
    /// ([`RegistryError::DamagedRun`]).
    pub fn index_run(&mut self, dir: impl AsRef<Path>) -> Result<RunRecord> {
        self.writable("index a run")?;
        let dir = self.run_folder(dir.as_ref())?;
        let record = RunRecord::read(&dir)?;
        let key = ingest::folder_key(RUNS_DIR, &record.run_id);
        if let Err(error) = quarantine_if_damaged(&dir, &record.run_id) {
            if matches!(error, RegistryError::DamagedRun { .. }) {
                self.forget(RUNS_DIR, &record.run_id)?;
            }
            return Err(error);
        }
        let known = ingest::was_ingested(&self.conn, &self.db, &key)?;
        let tx = self
            .conn
            .transaction()
            .map_err(db_error(&self.db, "begin indexing"))?;
        catalog::upsert_run(&tx, &self.db, &dir, &record)?;
        match ingest::ingest_folder(&tx, &self.db, RUNS_DIR, &dir, known) {
            Ok(()) => {}
            Err(IngestError::Catalog(error)) => return Err(error),
            Err(IngestError::File { file, message }) => {
                drop(tx);
                let error = ingest::move_aside(&dir, file, message);
                self.forget(RUNS_DIR, &record.run_id)?;
                return Err(error);
            }
        }
        tx.commit()
            .map_err(db_error(&self.db, format!("commit run {}", record.run_id)))?;
        if !self.predictions_live && dir.join(crate::rows::PREDICTIONS.file_name()).is_file() {
            // The first predictions file: the view reads files from now on.
            catalog::store_predictions_views(&self.conn, &self.db, &self.root, true)?;
            self.predictions_live = true;
        }
        ingest::recluster_if_grown(&mut self.conn, &self.db)?;
        Ok(record)
    }

    /// Indexes every complete run folder the catalog does not know yet, and again every one
    /// whose files changed since it was indexed (each folder's files are compared by size and
    /// modification time: a run recomputed, or a file torn on disk, which moves the run aside
    /// as [`RegistryError::DamagedRun`] in the report's skipped folders); forgets the rows of
    /// folders that are gone; ingests new or changed suit evaluations. The way to catch up
    /// after a crash between a run's rename and its indexing, before planning a resume.
    ///
    /// A folder enters and leaves `runs/` only by rename, so when `runs/` itself has not
    /// changed since the last call stored its stamp (modification time, size, inode:
    /// [`ingest::listing_stamp`]), nothing can be new and the walk is skipped: the call then
    /// costs what opening the catalog costs, however many runs it holds. A file rewritten in
    /// place inside a run folder (by hand: gaitcast never does) is found by
    /// [`index_changed`](Self::index_changed), which always walks.
    pub fn index_new(&mut self) -> Result<IndexReport> {
        self.index_folders(false)
    }

    /// The listing stamp of `<root>/<dir>` now ([`ingest::listing_stamp`]), and whether it is
    /// the one the last walk or load stored.
    pub(crate) fn listing(&self, dir: &str) -> (Option<String>, bool) {
        let stamp = ingest::listing_stamp(&self.root, dir);
        let unchanged = stamp.is_some()
            && catalog::read_meta_value(&self.conn, &self.db, &ingest::listing_key(dir))
                .is_ok_and(|stored| stored == stamp);
        (stamp, unchanged)
    }

    /// [`index_new`](Self::index_new) with the walk over every folder whatever the stamps say:
    /// a file changed in place is re-read (or its torn folder moved aside), a folder copied in
    /// by means that left the listing's stamp as it was is indexed.
    pub fn index_changed(&mut self) -> Result<IndexReport> {
        self.index_folders(true)
    }

    fn index_folders(&mut self, walk: bool) -> Result<IndexReport> {
        self.writable("index runs")?;
        let mut report = IndexReport::default();
        // Read before the walk: a run committed during it changes the folder after this.
        let (stamp, unchanged) = self.listing(RUNS_DIR);
        let unchanged = unchanged && !walk;
        if !unchanged {
            self.walk_runs(&mut report)?;
            let key = ingest::listing_key(RUNS_DIR);
            catalog::set_or_clear_meta(&self.conn, &self.db, &key, stamp.as_deref())?;
        }
        // A run moved aside keeps nothing in the catalog: not its rows, not its run.
        for skipped in &report.skipped {
            if let RegistryError::DamagedRun { .. } = skipped.error {
                self.forget_if_indexed(&skipped.dir)?;
            }
        }
        self.sync_suit_evals(walk)?;
        if !unchanged {
            self.sync_predictions_view()?;
        }
        ingest::recluster_if_grown(&mut self.conn, &self.db)?;
        Ok(report)
    }

    /// The walk of [`index_changed`](Self::index_changed) over `runs/`.
    fn walk_runs(&mut self, report: &mut IndexReport) -> Result<()> {
        // A file DuckDB cannot read aborts the transaction: its folder is moved aside and the
        // batch done again without it (at most once per damaged folder).
        loop {
            let known = self.run_ids()?;
            let signatures = ingest::stored_signatures(&self.conn, &self.db, RUNS_DIR)?;
            let folders = catalog::run_folders(&self.root)?;
            // One `stat` per file of every folder: the cost of catching up that grows with the
            // history, spread over the cores.
            let current = in_parallel(&folders, |dir| ingest::signature(dir));
            let tx = self
                .conn
                .transaction()
                .map_err(db_error(&self.db, "begin indexing"))?;
            let mut failed = None;
            let mut batch = IndexReport::default();
            let mut present = BTreeSet::new();
            for (dir, signature) in folders.into_iter().zip(current) {
                let name = ingest::folder_name(&dir).to_owned();
                let key = ingest::folder_key(RUNS_DIR, &name);
                let stored = signatures.get(&key);
                present.insert(key);
                if known.contains(&name) && stored.is_some_and(|s| *s == signature) {
                    continue;
                }
                if let Some(failure) = index_into(&tx, &self.db, dir, stored.is_some(), &mut batch)?
                {
                    failed = Some(failure);
                    break;
                }
            }
            if let Some((dir, file, message)) = failed {
                drop(tx);
                // The folders moved aside in this attempt are gone from the next one.
                report.skipped.extend(
                    batch
                        .skipped
                        .into_iter()
                        .filter(|s| matches!(s.error, RegistryError::DamagedRun { .. })),
                );
                let name = ingest::folder_name(&dir).to_owned();
                let error = ingest::move_aside(&dir, file, message);
                if let RegistryError::Io { .. } = error {
                    return Err(error);
                }
                self.forget(RUNS_DIR, &name)?;
                report.skipped.push(SkippedRun { dir, error });
                continue;
            }
            // A folder that is gone (moved aside, deleted) keeps no rows in the result tables.
            let runs_prefix = format!("{RUNS_DIR}/");
            for key in signatures.keys() {
                if let Some(name) = key.strip_prefix(&runs_prefix)
                    && !present.contains(key)
                {
                    ingest::forget_folder(&tx, &self.db, RUNS_DIR, name)?;
                }
            }
            tx.commit()
                .map_err(db_error(&self.db, "commit the new runs"))?;
            report.indexed.extend(batch.indexed);
            report.skipped.extend(batch.skipped);
            return Ok(());
        }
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
        // The history first: appended (never rewritten) when the spec text is new, so a spec
        // replaced below stays on record with the time it was first given.
        let history = RegistryLayout::new(&self.root).experiment_history(name);
        if let Some(version) =
            crate::history::append_if_new(&history, name, Some(&spec_path), yaml, &added_at)?
        {
            catalog::insert_experiment_version(&self.conn, &self.db, &version)?;
        }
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

    /// Ingests the suit evaluation folders that are new or changed since they were read (and
    /// forgets the rows of those that are gone), and points the `predictions` view at files
    /// once a run has some: for a writer that added a folder outside a run's indexing (a suit
    /// evaluation).
    /// A reader has nothing to refresh: it reads what the writer ingested.
    pub fn refresh_views(&mut self) -> Result<()> {
        if self.access != Access::ReadWrite {
            return Ok(());
        }
        self.sync_suit_evals(false)?;
        self.sync_predictions_view()
    }

    /// Ingests the suit evaluation folders not read yet or changed since, in one transaction;
    /// an evaluation folder DuckDB cannot read is an error naming its file (the folder stays).
    fn sync_suit_evals(&mut self, walk: bool) -> Result<()> {
        let dir = gaitcast_layout::RegistryLayout::SUIT_EVALS_DIR;
        // As for the runs: evaluations are committed and replaced by rename.
        let (stamp, unchanged) = self.listing(dir);
        if unchanged && !walk {
            return Ok(());
        }
        self.walk_suit_evals(dir)?;
        let key = ingest::listing_key(dir);
        catalog::set_or_clear_meta(&self.conn, &self.db, &key, stamp.as_deref())
    }

    fn walk_suit_evals(&mut self, dir: &str) -> Result<()> {
        let signatures = ingest::stored_signatures(&self.conn, &self.db, dir)?;
        let folders = ingest::complete_folders(&self.root, dir)?;
        let tx = self
            .conn
            .transaction()
            .map_err(db_error(&self.db, "begin reading the suit evaluations"))?;
        let mut present = BTreeSet::new();
        for folder in folders {
            let name = ingest::folder_name(&folder).to_owned();
            let key = ingest::folder_key(dir, &name);
            let stored = signatures.get(&key);
            present.insert(key);
            if stored.is_some_and(|s| *s == ingest::signature(&folder)) {
                continue;
            }
            match ingest::ingest_folder(&tx, &self.db, dir, &folder, stored.is_some()) {
                Ok(()) => {}
                Err(IngestError::Catalog(error)) => return Err(error),
                Err(IngestError::File { file, message }) => {
                    return Err(RegistryError::Db {
                        path: file,
                        what: "read a suit evaluation's file".to_owned(),
                        message,
                    });
                }
            }
        }
        let prefix = format!("{dir}/");
        for key in signatures.keys() {
            if let Some(name) = key.strip_prefix(&prefix)
                && !present.contains(key)
            {
                ingest::forget_folder(&tx, &self.db, dir, name)?;
            }
        }
        tx.commit()
            .map_err(db_error(&self.db, "commit the suit evaluations"))
    }

    /// Makes the stored `predictions` view read files once any run has one (a run indexed
    /// through [`Registry::index_new`] may bring the first).
    fn sync_predictions_view(&mut self) -> Result<()> {
        if self.predictions_live {
            return Ok(());
        }
        let file = crate::rows::PREDICTIONS.file_name();
        let any = catalog::run_folders(&self.root)?
            .iter()
            .any(|dir| dir.join(&file).is_file());
        if any {
            catalog::store_predictions_views(&self.conn, &self.db, &self.root, true)?;
            self.predictions_live = true;
        }
        Ok(())
    }

    /// Deletes a folder's rows from the result tables and, for a run, its row, parameters and
    /// model, in one transaction.
    fn forget(&mut self, dir: &str, name: &str) -> Result<()> {
        let tx = self
            .conn
            .transaction()
            .map_err(db_error(&self.db, format!("begin forgetting {dir}/{name}")))?;
        ingest::forget_folder(&tx, &self.db, dir, name)?;
        if dir == RUNS_DIR {
            catalog::forget_run(&tx, &self.db, name)?;
        }
        tx.commit()
            .map_err(db_error(&self.db, format!("forget {dir}/{name}")))
    }

    fn forget_if_indexed(&mut self, dir: &Path) -> Result<()> {
        let name = ingest::folder_name(dir).to_owned();
        self.forget(RUNS_DIR, &name)
    }

    /// For a reader of a schema-1 catalog: every kind as a temporary view over the files, as
    /// that schema read them. One torn file fails them all: the damaged runs are moved aside
    /// (each a [`RegistryWarning::DamagedRun`]) and the views written once more.
    pub(crate) fn write_legacy_views(&mut self) -> Result<()> {
        let sql = views::legacy_views_sql(&self.root);
        if let Err(error) = self.conn.execute_batch(&sql) {
            let moved = self.quarantine_damaged_runs()?;
            if moved.is_empty() {
                return Err(db_error(&self.db, "write the views")(error));
            }
            return self.write_legacy_views();
        }
        Ok(())
    }

    /// Checks every complete run folder's Parquet files; each damaged run is moved aside (a
    /// [`RegistryWarning::DamagedRun`] in the handle's warnings) and, in a writable catalog,
    /// removed from its tables so that nothing lists a run whose results are gone. Returns the
    /// moved ids.
    fn quarantine_damaged_runs(&mut self) -> Result<Vec<String>> {
        let mut moved = Vec::new();
        for dir in catalog::run_folders(&self.root)? {
            let run_id = ingest::folder_name(&dir).to_owned();
            match quarantine_if_damaged(&dir, &run_id) {
                Ok(()) => {}
                Err(error @ RegistryError::DamagedRun { .. }) => {
                    self.warnings.extend(RegistryWarning::damaged(&error));
                    moved.push(run_id);
                }
                Err(error) => return Err(error),
            }
        }
        if self.access != Access::ReadOnly {
            for run_id in &moved {
                catalog::forget_run(&self.conn, &self.db, run_id)?;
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
        let name = ingest::folder_name(&dir);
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

/// Loads everything the files under `root` hold into a fresh catalog, in bulk: the experiments
/// from their copies, every complete run folder's `run.json` (through the appender, a few
/// statements for all of them), every folder's result rows (one statement per kind,
/// [`ingest::ingest_all`]) and the deployment log; then writes the views and stamps the
/// schema. The catalog is fresh (a rebuild's new file, a snapshot, a new or upgraded catalog
/// whose tables start empty), so a failure part-way leaves nothing that a new load would not
/// redo. What it works around (damaged runs moved aside, a torn last line of the log) goes
/// to `warnings`.
pub(crate) fn load_all(
    conn: &Connection,
    db: &Path,
    root: &Path,
    warnings: &mut Vec<RegistryWarning>,
) -> Result<IndexReport> {
    let mut report = IndexReport::default();
    // Taken before the folders are listed: what the loaded catalog holds as of then.
    let stamps =
        ingest::FOLDER_DIRS.map(|dir| (ingest::listing_key(dir), ingest::listing_stamp(root, dir)));
    for (name, yaml, sidecar) in experiment_copies(root)? {
        let spec_path = sidecar
            .as_ref()
            .and_then(|sidecar| sidecar.spec_path.as_deref());
        let added_at = sidecar
            .as_ref()
            .and_then(|sidecar| sidecar.added_at.as_deref());
        catalog::upsert_experiment(conn, db, &name, spec_path, Some(&yaml), added_at)?;
        let history = RegistryLayout::new(root).experiment_history(&name);
        for version in crate::history::read(&history)? {
            catalog::insert_experiment_version(conn, db, &version)?;
        }
        if let Some(sidecar) = &sidecar {
            catalog::set_experiment_runs(conn, db, &name, &sidecar.runs)?;
        }
        crate::declare::load(conn, db, root, &name)?;
        report.experiments += 1;
    }
    let mut records = Vec::new();
    let folders = catalog::run_folders(root)?;
    let read = in_parallel(&folders, |dir| {
        RunRecord::read(dir).and_then(|record| {
            quarantine_if_damaged(dir, &record.run_id)?;
            Ok(record)
        })
    });
    for (dir, read) in folders.into_iter().zip(read) {
        match read {
            Ok(record) => records.push((dir, record)),
            Err(error) => report.skipped.push(SkippedRun { dir, error }),
        }
    }
    let refused = catalog::insert_runs_bulk(conn, db, &records)?;
    for (dir, record) in &records {
        if !refused.iter().any(|(refused, _)| refused == dir) {
            report.indexed.push(record.run_id.clone());
        }
    }
    report.skipped.extend(
        refused
            .into_iter()
            .map(|(dir, error)| SkippedRun { dir, error }),
    );
    let predictions_live = ingest::ingest_all(conn, db, root, &mut report, warnings)?;
    let damaged: BTreeSet<&str> = report
        .skipped
        .iter()
        .filter_map(|skipped| match &skipped.error {
            RegistryError::DamagedRun { run_id, .. } => Some(run_id.as_str()),
            _ => None,
        })
        .collect();
    report.indexed.retain(|id| !damaged.contains(id.as_str()));
    let log = RegistryLayout::new(root).deployment_log();
    for deployment in crate::deploy::read_deployment_log(&log, warnings)? {
        crate::deploy::insert_deployment(conn, db, &deployment)?;
        report.deployments += 1;
    }
    crate::alias::sync_aliases(conn, db, root, warnings)?;
    catalog::finish_schema(conn, db, root, predictions_live)?;
    for (key, stamp) in &stamps {
        catalog::set_or_clear_meta(conn, db, key, stamp.as_deref())?;
    }
    Ok(report)
}

/// `work` on every item, spread over the machine's cores (a rebuild reads and checks 10,000 run
/// folders: a `run.json` and five Parquet footers each, independent of one another); the
/// results in the items' order.
pub(crate) fn in_parallel<T: Sync, R: Send>(items: &[T], work: impl Fn(&T) -> R + Sync) -> Vec<R> {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    // Below a few hundred items a thread costs more than it saves.
    if threads < 2 || items.len() < 256 {
        return items.iter().map(work).collect();
    }
    let chunk = items.len().div_ceil(threads);
    let work = &work;
    std::thread::scope(|scope| {
        let handles: Vec<_> = items
            .chunks(chunk)
            .map(|part| scope.spawn(move || part.iter().map(work).collect::<Vec<R>>()))
            .collect();
        handles
            .into_iter()
            .flat_map(|handle| match handle.join() {
                Ok(results) => results,
                // A panic in `work` is a bug: carry it on in this thread.
                Err(panic) => std::panic::resume_unwind(panic),
            })
            .collect()
    })
}

/// Fills the result tables of a catalog that has none yet (a new catalog over existing folders,
/// or one upgraded from schema 1) from the files, and stamps the schema. The runs a schema-1
/// catalog indexed stay as they were. Damaged runs moved aside go to `warnings`.
pub(crate) fn load_rows(
    conn: &Connection,
    db: &Path,
    root: &Path,
    warnings: &mut Vec<RegistryWarning>,
) -> Result<IndexReport> {
    let mut report = IndexReport::default();
    let predictions_live = ingest::ingest_all(conn, db, root, &mut report, warnings)?;
    catalog::finish_schema(conn, db, root, predictions_live)?;
    Ok(report)
}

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

/// Indexes one run folder inside a batch ([`Registry::index_new`]): a folder that breaks the
/// contract (or whose Parquet footer is torn, moved aside) is reported in `report` and skipped;
/// a catalog failure is an error. A file DuckDB cannot read while its rows are ingested is
/// returned (folder, file, message): it has aborted the transaction, and the caller moves the
/// folder aside and does the batch again.
fn index_into(
    conn: &Connection,
    db: &Path,
    dir: PathBuf,
    known: bool,
    report: &mut IndexReport,
) -> Result<Option<(PathBuf, PathBuf, String)>> {
    let indexed = RunRecord::read(&dir).and_then(|record| {
        quarantine_if_damaged(&dir, &record.run_id)?;
        catalog::upsert_run(conn, db, &dir, &record)?;
        Ok(record.run_id)
    });
    let run_id = match indexed {
        Ok(run_id) => Some(run_id),
        Err(error @ RegistryError::Db { .. }) => return Err(error),
        Err(error @ RegistryError::DamagedRun { .. }) => {
            report.skipped.push(SkippedRun { dir, error });
            return Ok(None);
        }
        Err(error) => {
            report.skipped.push(SkippedRun {
                dir: dir.clone(),
                error,
            });
            // Its rows are still read, as the views over the files showed them.
            None
        }
    };
    match ingest::ingest_folder(conn, db, RUNS_DIR, &dir, known) {
        Ok(()) => {}
        Err(IngestError::Catalog(error)) => return Err(error),
        Err(IngestError::File { file, message }) => return Ok(Some((dir, file, message))),
    }
    if let Some(run_id) = run_id {
        report.indexed.push(run_id);
    }
    Ok(None)
}

/// An experiment as the registry's files hold it (its spec copy and side file), read without
/// the catalog: what a reader that must not wait for a writer's lock can list.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedExperiment {
    pub name: String,
    /// The spec the copy came from, as given when it was added.
    pub spec_path: Option<String>,
    pub added_at: Option<String>,
    /// The runs the experiment plans (ids).
    pub runs: Vec<String>,
}

/// Every experiment whose spec copy is under `<root>/experiments/`, in name order.
pub fn planned_experiments(root: &Path) -> Result<Vec<PlannedExperiment>> {
    Ok(experiment_copies(root)?
        .into_iter()
        .map(|(name, _, sidecar)| {
            let sidecar = sidecar.unwrap_or_else(|| ExperimentSidecar {
                name: name.clone(),
                spec_path: None,
                added_at: None,
                runs: Vec::new(),
            });
            PlannedExperiment {
                name,
                spec_path: sidecar.spec_path,
                added_at: sidecar.added_at,
                runs: sidecar.runs,
            }
        })
        .collect())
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
