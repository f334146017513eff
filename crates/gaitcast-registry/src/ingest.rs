//! Ingestion: the rows of a folder's Parquet files copied into the catalog's tables, so that a
//! query reads DuckDB's own storage instead of opening every run's files.
//!
//! Every kind but `predictions` ([`views::is_ingested`]) has a table of its name with the
//! contract's columns. A folder (`runs/<id>` or `suit-evals/<id>`) is ingested by one
//! `INSERT … SELECT FROM read_parquet('<its file>')` per kind, inside the indexing transaction:
//! the cost of indexing one run does not depend on how many came before. A folder's rows are
//! keyed by its name in the kind's first column (`run_id`, `eval_id`: the writers pass the
//! folder's id there). The table `ingested(folder, signature)` records each folder read and the
//! sizes and modification times of its files then: re-ingesting a folder deletes its rows
//! first (so it never duplicates them), a folder never seen skips those deletes (which scan the
//! tables), and [`crate::Registry::index_new`] re-reads exactly the folders whose files changed
//! since (a torn file included).
//!
//! The Parquet files stay the source of truth: a rebuild, a snapshot, a fresh catalog and the
//! upgrade of a catalog from before ingestion fill the tables in bulk ([`ingest_all`]): one
//! statement per kind over the list of every folder's file.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use duckdb::{Connection, params};
use gaitcast_layout::RegistryLayout;

use crate::catalog::{RUNS_DIR, db_error};
use crate::error::{RegistryError, Result};
use crate::index::{IndexReport, SkippedRun, in_parallel};
use crate::views::{self, ParquetKind, ident, ingested_kinds};
use crate::warning::RegistryWarning;

/// How many files one bulk statement reads: one statement per kind in practice (a registry of
/// 10,000 runs takes five), while keeping each statement's text a few hundred kilobytes.
const FILES_PER_STATEMENT: usize = 2_000;

/// The two folders of the registry root whose complete subfolders hold Parquet files.
pub(crate) const FOLDER_DIRS: [&str; 2] = [RUNS_DIR, RegistryLayout::SUIT_EVALS_DIR];

/// A folder's name (its run or evaluation id); empty for a path that has none, which no
/// complete folder is.
pub(crate) fn folder_name(folder: &Path) -> &str {
    folder
        .file_name()
        .and_then(|name| name.to_str())
        .unwrap_or_default()
}

/// The catalog's key of a folder: `runs/<id>` or `suit-evals/<id>`.
pub(crate) fn folder_key(dir: &str, name: &str) -> String {
    format!("{dir}/{name}")
}

/// What a folder's files were when it was ingested: name, size, modification time and inode of its
/// description (`run.json`, `eval.json`) and of each Parquet file, in name order. Any rewrite,
/// truncation or new file changes it; reading it costs one `stat` per file.
pub(crate) fn signature(folder: &Path) -> String {
    let Ok(entries) = std::fs::read_dir(folder) else {
        return String::new();
    };
    let mut parts: Vec<String> = entries
        .flatten()
        .filter_map(|entry| {
            let name = entry.file_name().to_str()?.to_owned();
            let counted = name.ends_with(".parquet") || name.ends_with(".json");
            if !counted {
                return None;
            }
            let meta = entry.metadata().ok()?;
            let modified = meta
                .modified()
                .ok()
                .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
                .map_or(0, |d| d.as_nanos());
            Some(format!("{name}:{}:{modified}:{}", meta.len(), inode(&meta)))
        })
        .collect();
    parts.sort();
    parts.join(";")
}

/// The file's inode: a file replaced by a new one of the same size within the clock's
/// granularity still differs.
#[cfg(unix)]
fn inode(meta: &std::fs::Metadata) -> u64 {
    std::os::unix::fs::MetadataExt::ino(meta)
}

#[cfg(not(unix))]
fn inode(_meta: &std::fs::Metadata) -> u64 {
    0
}

/// The complete subfolders of `<root>/<dir>` (names not starting with a dot), sorted.
pub(crate) fn complete_folders(root: &Path, dir: &str) -> Result<Vec<PathBuf>> {
    let parent = root.join(dir);
    let entries = match std::fs::read_dir(&parent) {
        Ok(entries) => entries,
        Err(error) if error.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(source) => {
            return Err(RegistryError::Io {
                path: parent,
                what: "list the result folders",
                source,
            });
        }
    };
    let mut folders: Vec<PathBuf> = entries
        .flatten()
        .filter(|entry| {
            entry
                .file_name()
                .to_str()
                .is_some_and(|name| !name.starts_with('.'))
                && entry.path().is_dir()
        })
        .map(|entry| entry.path())
        .collect();
    folders.sort();
    Ok(folders)
}

/// The signatures of every folder ingested, by key.
pub(crate) fn stored_signatures(
    conn: &Connection,
    db: &Path,
    dir: &str,
) -> Result<BTreeMap<String, String>> {
    let what = "list the ingested folders";
    let mut statement = conn
        .prepare("SELECT folder, signature FROM ingested WHERE starts_with(folder, ?)")
        .map_err(db_error(db, what))?;
    let rows = statement
        .query_map(params![format!("{dir}/")], |row| {
            Ok((row.get::<_, String>(0)?, row.get::<_, String>(1)?))
        })
        .map_err(db_error(db, what))?;
    rows.collect::<duckdb::Result<_>>()
        .map_err(db_error(db, what))
}

/// How long after a folder's last change its listing stamp is trusted: file times come from a
/// coarse clock (a few milliseconds; a second on some file systems), so a folder changed again
/// within the same tick as the read could keep the time read.
const RACY: std::time::Duration = std::time::Duration::from_secs(2);

/// The `gaitcast_meta` key of the listing stamp of `<root>/<dir>`.
pub(crate) fn listing_key(dir: &str) -> String {
    format!("listing.{dir}")
}

/// A stamp of the listing of `<root>/<dir>` (`runs/`, `suit-evals/`): the folder's own
/// modification time, size and inode. Folders enter and leave those listings only by rename
/// (a run is committed whole, a replaced or damaged one moved aside), and every rename in or
/// out changes the stamp; a file rewritten in place inside a folder does not
/// ([`crate::Registry::index_changed`] walks for that). `None` when the folder is missing, or
/// changed less than [`RACY`] before this read (or in the future): such a stamp could miss a
/// change made right after it, and is not stored.
pub(crate) fn listing_stamp(root: &Path, dir: &str) -> Option<String> {
    let now = std::time::SystemTime::now();
    let meta = std::fs::metadata(root.join(dir)).ok()?;
    let modified = meta.modified().ok()?;
    if now.duration_since(modified).map_or(true, |age| age < RACY) {
        return None;
    }
    let ns = modified
        .duration_since(std::time::UNIX_EPOCH)
        .ok()?
        .as_nanos();
    Some(format!("{ns}:{}:{}", meta.len(), inode(&meta)))
}

/// Whether the folder `key` was ingested before (a primary-key look-up).
pub(crate) fn was_ingested(conn: &Connection, db: &Path, key: &str) -> Result<bool> {
    conn.query_row(
        "SELECT count(*) FROM ingested WHERE folder = ?",
        params![key],
        |row| row.get::<_, i64>(0),
    )
    .map(|count| count > 0)
    .map_err(db_error(db, format!("look up the ingested folder {key}")))
}

/// Why a folder's rows could not be ingested.
#[derive(Debug)]
pub(crate) enum IngestError {
    /// DuckDB could not read one of its files (torn, or not Parquet): the folder is damaged.
    File {
        /// The file.
        file: PathBuf,
        /// DuckDB's message.
        message: String,
    },
    /// The catalog failed.
    Catalog(RegistryError),
}

impl From<RegistryError> for IngestError {
    fn from(error: RegistryError) -> Self {
        Self::Catalog(error)
    }
}

fn first_column(kind: &ParquetKind) -> &'static str {
    kind.columns[0].name
}

/// Replaces the rows of the folder `folder` (under `<root>/<dir>`) in the kinds' tables and
/// records its signature. `known`: it was ingested before, so its old rows are deleted first.
pub(crate) fn ingest_folder(
    conn: &Connection,
    db: &Path,
    dir: &str,
    folder: &Path,
    known: bool,
) -> std::result::Result<(), IngestError> {
    let name = folder_name(folder);
    let key = folder_key(dir, name);
    if known {
        delete_rows(conn, db, dir, name, "replace the rows of")?;
    }
    for kind in ingested_kinds().filter(|kind| kind.dir == dir) {
        let file = folder.join(kind.file_name());
        if file.is_file() {
            let select = views::select_files(kind, std::slice::from_ref(&file), true);
            let failed = |message: String| IngestError::File {
                file: file.clone(),
                message,
            };
            conn.execute_batch(&format!("INSERT INTO {} {select}", ident(kind.name)))
                .map_err(|error| failed(error.to_string()))?;
            if kind.name == crate::rows::METRICS.name {
                crate::sums::add(conn, &select).map_err(failed)?;
            }
        }
    }
    conn.execute(
        "INSERT OR REPLACE INTO ingested VALUES (?, ?)",
        params![key, signature(folder)],
    )
    .map_err(db_error(db, format!("record the ingested folder {key}")))?;
    Ok(())
}

/// Deletes the rows of the folder `name` under `<root>/<dir>` from each of its kinds' tables
/// (keyed by the kind's first column) and, for a run, from the running sums; `what` names the step in an error (`… <dir>/<name>`).
fn delete_rows(conn: &Connection, db: &Path, dir: &str, name: &str, what: &str) -> Result<()> {
    // The run's metrics leave the running sums before they leave `metrics`.
    if dir == RUNS_DIR {
        crate::sums::subtract_run(conn, db, name)?;
    }
    for kind in ingested_kinds().filter(|kind| kind.dir == dir) {
        conn.execute(
            &format!(
                "DELETE FROM {} WHERE {} = ?",
                ident(kind.name),
                ident(first_column(kind))
            ),
            params![name],
        )
        .map_err(db_error(db, format!("{what} {}", folder_key(dir, name))))?;
    }
    Ok(())
}

/// Deletes the rows of the folder `name` under `<root>/<dir>` from the kinds' tables and
/// forgets that it was ingested.
pub(crate) fn forget_folder(conn: &Connection, db: &Path, dir: &str, name: &str) -> Result<()> {
    let key = folder_key(dir, name);
    delete_rows(conn, db, dir, name, "forget the rows of")?;
    conn.execute("DELETE FROM ingested WHERE folder = ?", params![key])
        .map_err(db_error(db, format!("forget the ingested folder {key}")))?;
    Ok(())
}

/// Moves a damaged folder aside to `.damaged-<name>-<pid>` beside it (a dot-name: nothing
/// reads it, no plan counts it done) and returns the error that says so.
pub(crate) fn move_aside(folder: &Path, file: PathBuf, detail: String) -> RegistryError {
    let name = folder_name(folder).to_owned();
    let aside = folder.with_file_name(format!(".damaged-{name}-{}", std::process::id()));
    if let Err(source) = std::fs::rename(folder, &aside) {
        return RegistryError::Io {
            path: folder.to_path_buf(),
            what: "move a damaged run aside",
            source,
        };
    }
    RegistryError::DamagedRun {
        run_id: name,
        file,
        detail,
        aside,
    }
}

/// Fills the kinds' tables from every complete folder under `root`, in bulk: one statement per
/// kind over the list of the folders' files (a few thousand files per statement). Starts from
/// empty tables, so an interrupted fill is simply redone. A file DuckDB cannot read fails its
/// statement; that kind is then read folder by folder and each folder whose file fails is moved
/// aside ([`RegistryError::DamagedRun`] in `report.skipped`, and a
/// [`RegistryWarning::DamagedRun`] in `warnings`), its rows of the other kinds removed.
/// Returns whether any run folder holds a predictions file (the `predictions` view has files
/// to read).
pub(crate) fn ingest_all(
    conn: &Connection,
    db: &Path,
    root: &Path,
    report: &mut IndexReport,
    warnings: &mut Vec<RegistryWarning>,
) -> Result<bool> {
    let mut clear = String::from("DELETE FROM ingested;\n");
    for kind in ingested_kinds() {
        clear.push_str(&format!("DELETE FROM {};\n", ident(kind.name)));
    }
    conn.execute_batch(&clear)
        .map_err(db_error(db, "clear the result tables"))?;
    let mut predictions_live = false;
    for dir in FOLDER_DIRS {
        let mut folders = complete_folders(root, dir)?;
        for kind in ingested_kinds().filter(|kind| kind.dir == dir) {
            let with_file: Vec<&PathBuf> = folders
                .iter()
                .filter(|folder| folder.join(kind.file_name()).is_file())
                .collect();
            // The files grouped by their Parquet schema (in practice one group: every writer of
            // this build writes the contract's), each group read without DuckDB unifying its
            // schemas file by file. A file whose footer does not read is a group of its own.
            let schemas = in_parallel(&with_file, |folder| {
                schema_key(&folder.join(kind.file_name()))
            });
            let mut groups: BTreeMap<Option<String>, Vec<&PathBuf>> = BTreeMap::new();
            for (folder, schema) in with_file.iter().zip(schemas) {
                groups.entry(schema).or_default().push(folder);
            }
            let mut damaged: Vec<PathBuf> = Vec::new();
            let chunks = groups.iter().flat_map(|(schema, group)| {
                group
                    .chunks(FILES_PER_STATEMENT)
                    .map(move |chunk| (schema.is_some(), chunk))
            });
            for (one_schema, chunk) in chunks {
                let files: Vec<PathBuf> = chunk
                    .iter()
                    .map(|folder| folder.join(kind.file_name()))
                    .collect();
                let order = views::cluster_key(kind)
                    .map(|key| format!(" ORDER BY {key}"))
                    .unwrap_or_default();
                let sql = format!(
                    "INSERT INTO {} {}{order}",
                    ident(kind.name),
                    views::select_files(kind, &files, one_schema)
                );
                if conn.execute_batch(&sql).is_ok() {
                    continue;
                }
                // One bad file fails the statement (and so inserts nothing): read this chunk
                // one folder at a time to find it.
                for folder in chunk {
                    match ingest_one_kind(conn, kind, folder) {
                        Ok(()) => {}
                        Err((file, message)) => {
                            let name = folder_name(folder);
                            forget_folder(conn, db, dir, name)?;
                            if dir == RUNS_DIR {
                                crate::catalog::forget_run(conn, db, name)?;
                            }
                            let error = move_aside(folder, file, message);
                            if let RegistryError::Io { .. } = error {
                                return Err(error);
                            }
                            warnings.extend(RegistryWarning::damaged(&error));
                            report.skipped.push(SkippedRun {
                                dir: (*folder).clone(),
                                error,
                            });
                            damaged.push((*folder).clone());
                        }
                    }
                }
            }
            folders.retain(|folder| !damaged.contains(folder));
            if views::cluster_key(kind).is_some() {
                record_clustered(conn, db, kind)?;
            }
        }
        if dir == RUNS_DIR {
            predictions_live = folders
                .iter()
                .any(|folder| folder.join(crate::rows::PREDICTIONS.file_name()).is_file());
        }
        let mut appender = conn
            .appender("ingested")
            .map_err(db_error(db, "record the ingested folders"))?;
        let signatures = in_parallel(&folders, |folder| signature(folder));
        for (folder, signature) in folders.iter().zip(signatures) {
            let name = folder_name(folder);
            appender
                .append_row(params![folder_key(dir, name), signature])
                .map_err(db_error(db, "record the ingested folders"))?;
        }
        appender
            .flush()
            .map_err(db_error(db, "record the ingested folders"))?;
    }
    crate::sums::refill(conn, db)?;
    Ok(predictions_live)
}

/// The least number of rows appended unsorted to a clustered table before
/// [`recluster_if_grown`] sorts it again (about 140 runs of `metrics`).
const RECLUSTER_MIN_TAIL: i64 = 100_000;

/// The `gaitcast_meta` key holding how many rows of `kind`'s table were in its cluster order
/// when it was last sorted.
fn clustered_key(kind: &ParquetKind) -> String {
    format!("clustered_rows.{}", kind.name)
}

fn row_count(conn: &Connection, db: &Path, kind: &ParquetKind) -> Result<i64> {
    conn.query_row(
        &format!("SELECT count(*) FROM {}", ident(kind.name)),
        [],
        |row| row.get(0),
    )
    .map_err(db_error(db, format!("count the rows of {}", kind.name)))
}

/// Records that every row of `kind`'s table is in its cluster order (after a bulk load or a
/// sort).
fn record_clustered(conn: &Connection, db: &Path, kind: &ParquetKind) -> Result<()> {
    let rows = row_count(conn, db, kind)?;
    crate::catalog::set_meta(conn, db, &clustered_key(kind), &rows.to_string())
}

/// Sorts each clustered table ([`views::cluster_key`]) again once the rows appended since its
/// last sort exceed a fifth of it (and [`RECLUSTER_MIN_TAIL`]): the runs indexed one by one
/// append their rows unsorted, and a table built that way would be read whole by every curve.
/// Sorting when the tail has grown by a fixed fraction keeps the cost per indexed row constant
/// on average (the table is sorted about twenty times on the way to 10,000 runs), while a
/// single run's indexing stays independent of the history. The sort is one transaction that
/// swaps in a sorted copy, so a reader never sees the table half sorted. Returns whether it
/// sorted.
pub(crate) fn recluster_if_grown(conn: &mut Connection, db: &Path) -> Result<bool> {
    recluster_beyond(conn, db, RECLUSTER_MIN_TAIL)
}

/// [`recluster_if_grown`] with its least tail `min_tail`.
fn recluster_beyond(conn: &mut Connection, db: &Path, min_tail: i64) -> Result<bool> {
    let mut sorted = false;
    for kind in ingested_kinds() {
        let Some(key) = views::cluster_key(kind) else {
            continue;
        };
        let rows = row_count(conn, db, kind)?;
        let clustered: i64 = crate::catalog::read_meta_value(conn, db, &clustered_key(kind))?
            .and_then(|value| value.parse().ok())
            .unwrap_or(0);
        if rows - clustered <= min_tail.max(clustered / 5) {
            continue;
        }
        let table = ident(kind.name);
        let what = format!("sort the table {} again", kind.name);
        let tx = conn.transaction().map_err(db_error(db, what.clone()))?;
        tx.execute_batch(&format!(
            "CREATE OR REPLACE TABLE gaitcast_recluster AS SELECT * FROM {table} ORDER BY {key};
             DROP TABLE {table};
             ALTER TABLE gaitcast_recluster RENAME TO {table};"
        ))
        .map_err(db_error(db, what.clone()))?;
        crate::catalog::set_meta(&tx, db, &clustered_key(kind), &rows.to_string())?;
        tx.commit().map_err(db_error(db, what))?;
        sorted = true;
    }
    Ok(sorted)
}

/// The Parquet schema of `file` as text (names, types, repetition, in order): files with equal
/// keys can be read as one schema. `None` when the footer does not read (the bulk statement
/// will then fail and the folder be found and moved aside).
fn schema_key(file: &Path) -> Option<String> {
    use parquet::file::reader::FileReader;
    let reader =
        parquet::file::reader::SerializedFileReader::new(std::fs::File::open(file).ok()?).ok()?;
    Some(format!("{:?}", reader.metadata().file_metadata().schema()))
}

/// Inserts one folder's file of one kind; the file and DuckDB's message when it cannot be read.
fn ingest_one_kind(
    conn: &Connection,
    kind: &ParquetKind,
    folder: &Path,
) -> std::result::Result<(), (PathBuf, String)> {
    let file = folder.join(kind.file_name());
    let sql = format!(
        "INSERT INTO {} {}",
        ident(kind.name),
        views::select_files(kind, std::slice::from_ref(&file), true)
    );
    conn.execute_batch(&sql)
        .map_err(|error| (file, error.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `(metric, class)` of every row of `metrics`, in storage order.
    fn stored_order(conn: &Connection) -> Vec<(String, String)> {
        let mut statement = conn
            .prepare("SELECT metric, class FROM metrics ORDER BY rowid")
            .expect("prepare");
        statement
            .query_map([], |row| Ok((row.get(0)?, row.get(1)?)))
            .expect("query")
            .collect::<duckdb::Result<_>>()
            .expect("rows")
    }

    /// Appends `n` rows of run `run`, alternating metrics so that the appended order is not the
    /// cluster order.
    fn append(conn: &Connection, run: &str, n: i64) {
        conn.execute(
            "INSERT INTO metrics (run_id, metric, class, \"offset\", value) \
             SELECT ?, CASE WHEN i % 2 = 0 THEN 'auroc' ELSE 'accuracy' END, \
             CASE WHEN i % 3 = 0 THEN 'macro' ELSE 'SA' END, i, 0.5 FROM range(?) AS t(i)",
            params![run, n],
        )
        .expect("append rows");
    }

    fn is_sorted(order: &[(String, String)]) -> bool {
        order.windows(2).all(|pair| pair[0] <= pair[1])
    }

    #[test]
    fn a_grown_tail_is_sorted_again_and_a_small_one_is_left() {
        let db = Path::new("memory");
        let mut conn = Connection::open_in_memory().expect("DuckDB in memory");
        crate::catalog::ensure_schema(&conn, db).expect("schema");
        conn.execute_batch(&views::joined_views_sql())
            .expect("the joined views");
        conn.execute(
            "INSERT INTO runs (run_id, experiment, model, arch, protocol, status, path) \
             VALUES ('r1', 'e', 'm', 'tcn', 'cross-validation', 'done', 'runs/r1')",
            [],
        )
        .expect("a run");
        append(&conn, "r1", 30);
        assert!(!is_sorted(&stored_order(&conn)), "appended out of order");

        assert!(
            recluster_beyond(&mut conn, db, 10).expect("sort"),
            "30 > 10"
        );
        let order = stored_order(&conn);
        assert_eq!(order.len(), 30);
        assert!(is_sorted(&order), "{order:?}");
        let recorded = crate::catalog::read_meta_value(&conn, db, "clustered_rows.metrics");
        assert_eq!(recorded.expect("meta").as_deref(), Some("30"));

        // A tail of 5 rows is below the least tail: left as appended.
        append(&conn, "r1", 5);
        assert!(!recluster_beyond(&mut conn, db, 10).expect("no sort"));
        assert!(!is_sorted(&stored_order(&conn)));

        // 15 appended rows exceed it: sorted again, and the views still read the swapped table.
        append(&conn, "r1", 10);
        assert!(recluster_beyond(&mut conn, db, 10).expect("sort again"));
        assert!(is_sorted(&stored_order(&conn)));
        let joined: i64 = conn
            .query_row("SELECT count(*) FROM run_metrics", [], |row| row.get(0))
            .expect("the joined view over the sorted table");
        assert_eq!(joined, 45);
        // A table already sorted, with no tail, is not sorted once more.
        assert!(!recluster_beyond(&mut conn, db, 0).expect("nothing to do"));
    }
}
