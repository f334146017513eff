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
use crate::index::{IndexReport, SkippedRun};
use crate::views::{self, ParquetKind, ident, ingested_kinds};

/// How many files one bulk statement reads: one statement per kind in practice (a registry of
/// 10,000 runs takes five), while keeping each statement's text a few hundred kilobytes.
const FILES_PER_STATEMENT: usize = 2_000;

/// The two folders of the registry root whose complete subfolders hold Parquet files.
pub(crate) const FOLDER_DIRS: [&str; 2] = [RUNS_DIR, RegistryLayout::SUIT_EVALS_DIR];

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
pub(crate) fn stored_signatures(conn: &Connection, db: &Path) -> Result<BTreeMap<String, String>> {
    let what = "list the ingested folders";
    let mut statement = conn
        .prepare("SELECT folder, signature FROM ingested")
        .map_err(db_error(db, what))?;
    let rows = statement
        .query_map([], |row| {
            Ok((row.get::<_, String>(0)?, row.get::<_, String>(1)?))
        })
        .map_err(db_error(db, what))?;
    rows.collect::<duckdb::Result<_>>()
        .map_err(db_error(db, what))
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
    let name = folder
        .file_name()
        .and_then(|name| name.to_str())
        .unwrap_or_default();
    let key = folder_key(dir, name);
    for kind in ingested_kinds().filter(|kind| kind.dir == dir) {
        if known {
            conn.execute(
                &format!(
                    "DELETE FROM {} WHERE {} = ?",
                    ident(kind.name),
                    ident(first_column(kind))
                ),
                params![name],
            )
            .map_err(db_error(db, format!("replace the rows of {key}")))?;
        }
        let file = folder.join(kind.file_name());
        if file.is_file() {
            let sql = format!(
                "INSERT INTO {} {}",
                ident(kind.name),
                views::select_files(kind, std::slice::from_ref(&file))
            );
            conn.execute_batch(&sql)
                .map_err(|error| IngestError::File {
                    file: file.clone(),
                    message: error.to_string(),
                })?;
        }
    }
    conn.execute(
        "INSERT OR REPLACE INTO ingested VALUES (?, ?)",
        params![key, signature(folder)],
    )
    .map_err(db_error(db, format!("record the ingested folder {key}")))?;
    Ok(())
}

/// Deletes the rows of the folder `name` under `<root>/<dir>` from the kinds' tables and
/// forgets that it was ingested.
pub(crate) fn forget_folder(conn: &Connection, db: &Path, dir: &str, name: &str) -> Result<()> {
    let key = folder_key(dir, name);
    for kind in ingested_kinds().filter(|kind| kind.dir == dir) {
        conn.execute(
            &format!(
                "DELETE FROM {} WHERE {} = ?",
                ident(kind.name),
                ident(first_column(kind))
            ),
            params![name],
        )
        .map_err(db_error(db, format!("forget the rows of {key}")))?;
    }
    conn.execute("DELETE FROM ingested WHERE folder = ?", params![key])
        .map_err(db_error(db, format!("forget the ingested folder {key}")))?;
    Ok(())
}

/// Moves a damaged folder aside to `.damaged-<name>-<pid>` beside it (a dot-name: nothing
/// reads it, no plan counts it done) and returns the error that says so.
pub(crate) fn move_aside(folder: &Path, file: PathBuf, detail: String) -> RegistryError {
    let name = folder
        .file_name()
        .and_then(|name| name.to_str())
        .unwrap_or_default()
        .to_owned();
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
/// aside ([`RegistryError::DamagedRun`] in `report.skipped`), its rows of the other kinds
/// removed. Returns whether any run folder holds a predictions file (the `predictions` view
/// has files to read).
pub(crate) fn ingest_all(
    conn: &Connection,
    db: &Path,
    root: &Path,
    report: &mut IndexReport,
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
            let mut damaged: Vec<PathBuf> = Vec::new();
            for chunk in with_file.chunks(FILES_PER_STATEMENT) {
                let files: Vec<PathBuf> = chunk
                    .iter()
                    .map(|folder| folder.join(kind.file_name()))
                    .collect();
                let sql = format!(
                    "INSERT INTO {} {}",
                    ident(kind.name),
                    views::select_files(kind, &files)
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
                            let name = folder
                                .file_name()
                                .and_then(|name| name.to_str())
                                .unwrap_or_default();
                            forget_folder(conn, db, dir, name)?;
                            if dir == RUNS_DIR {
                                crate::catalog::forget_run(conn, db, name)?;
                            }
                            let error = move_aside(folder, file, message);
                            if let RegistryError::Io { .. } = error {
                                return Err(error);
                            }
                            eprintln!("registry: {error}");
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
        }
        if dir == RUNS_DIR {
            predictions_live = folders
                .iter()
                .any(|folder| folder.join(crate::rows::PREDICTIONS.file_name()).is_file());
        }
        let mut appender = conn
            .appender("ingested")
            .map_err(db_error(db, "record the ingested folders"))?;
        for folder in &folders {
            let name = folder
                .file_name()
                .and_then(|name| name.to_str())
                .unwrap_or_default();
            appender
                .append_row(params![folder_key(dir, name), signature(folder)])
                .map_err(db_error(db, "record the ingested folders"))?;
        }
        appender
            .flush()
            .map_err(db_error(db, "record the ingested folders"))?;
    }
    Ok(predictions_live)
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
        views::select_files(kind, std::slice::from_ref(&file))
    );
    conn.execute_batch(&sql)
        .map_err(|error| (file, error.to_string()))
}
