//! Opening a [`Registry`]: for writing, read-only, as an in-memory snapshot, or "for reading"
//! (read-only, or a snapshot while another process writes), and rebuilding its catalog from the
//! files. This module also owns the in-process guard that keeps two DuckDB instances off one
//! file.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use duckdb::{AccessMode, Config, Connection};

use crate::catalog::SchemaState;
use crate::catalog::{self, DB_FILE, db_error};
use crate::deploy;
use crate::error::{RegistryError, Result};
use crate::index::{IndexReport, load_all, load_rows};
use crate::views;
use crate::warning::RegistryWarning;
use gaitcast_layout::RegistryLayout;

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

/// The registry: the DuckDB catalog under a root folder and the views over its run folders.
///
/// See the [crate documentation](crate) for the layout, the views and example queries.
pub struct Registry {
    // Declared before the guard so that DuckDB closes the file before the guard lets another
    // handle in this process open it.
    pub(crate) conn: Connection,
    pub(crate) root: PathBuf,
    pub(crate) db: PathBuf,
    pub(crate) access: Access,
    /// Whether the `predictions` view reads files (it is the typed empty `SELECT` until a run
    /// brings the first).
    pub(crate) predictions_live: bool,
    /// What the open and the writes since worked around ([`Registry::warnings`]).
    pub(crate) warnings: Vec<RegistryWarning>,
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
        let db = RegistryLayout::new(&root).db();
        let guard = OpenGuard::acquire(&db, true)?;
        Self::open_inner(root, Access::ReadWrite, Some(guard))
    }

    /// Opens an existing catalog read-only: queries work, writes are refused. Several readers
    /// may share the file, but not with a writer. The views are made for this connection only,
    /// so a registry folder that was moved reads correctly.
    pub fn open_read_only(root: impl AsRef<Path>) -> Result<Self> {
        let root = prepare_root(root.as_ref(), false)?;
        let db = RegistryLayout::new(&root).db();
        if !db.is_file() {
            return Err(RegistryError::NoCatalog { path: db });
        }
        let guard = OpenGuard::acquire(&db, false)?;
        Self::open_inner(root, Access::ReadOnly, Some(guard))
    }

    /// Opens the registry under `root` for reading, the one way every reader opens it: the
    /// catalog file read-only, or, while another process holds its write lock, an in-memory
    /// snapshot built from the files ([`Registry::snapshot`]). Either way writes are refused.
    ///
    /// Fails with [`RegistryError::NoCatalog`] when `root` has no catalog file yet (nothing was
    /// ever run or rebuilt there).
    pub fn open_for_reading(root: impl AsRef<Path>) -> Result<Self> {
        let root = root.as_ref();
        let db = RegistryLayout::new(root).db();
        if !db.is_file() {
            return Err(RegistryError::NoCatalog { path: db });
        }
        match Self::open_read_only(root) {
            Err(RegistryError::Locked { .. }) => Ok(Self::snapshot(root)?.0),
            opened => opened,
        }
    }

    /// Builds an in-memory catalog from the files under `root` alone (as [`Registry::rebuild`]
    /// would) without touching the catalog file: the way to query while another process holds
    /// its write lock. The snapshot refuses writes; what the load worked around is in its
    /// [`warnings`](Self::warnings).
    pub fn snapshot(root: impl AsRef<Path>) -> Result<(Self, IndexReport)> {
        let root = prepare_root(root.as_ref(), false)?;
        let mut registry = Self::open_inner(root, Access::Snapshot, None)?;
        let report = load_all(
            &registry.conn,
            &registry.db,
            &registry.root,
            &mut registry.warnings,
        )?;
        registry.predictions_live =
            catalog::read_meta(&registry.conn, &registry.db)?.predictions_live;
        Ok((registry, report))
    }

    /// Recreates the catalog from the files under `root`: every complete `runs/*/run.json`, the
    /// experiment spec copies under `experiments/`, and the deployment log. The new catalog is
    /// built beside the old one and renamed over it, so a failed rebuild leaves the old one.
    ///
    /// Run folders that cannot be indexed are reported, not fatal; the warnings of the load
    /// come first in the new handle's [`warnings`](Self::warnings). Fails with
    /// [`RegistryError::Locked`] while another process holds the catalog.
    pub fn rebuild(root: impl AsRef<Path>) -> Result<(Self, IndexReport)> {
        let root = prepare_root(root.as_ref(), true)?;
        let db = RegistryLayout::new(&root).db();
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
        let fresh = RegistryLayout::new(&root).db_rebuild(std::process::id());
        remove_if_exists(&fresh)?;
        remove_if_exists(&wal_of(&fresh))?;
        let mut loaded = Vec::new();
        let built = (|| -> Result<IndexReport> {
            // The rows of a fresh catalog have no order to keep: without it DuckDB inserts the
            // files' rows in parallel instead of one ordered batch per file (a rebuild reads
            // thousands of small files).
            let bulk = config(Access::ReadWrite)?
                .with("preserve_insertion_order", "false")
                .map_err(|error| config_error(&fresh, error))?;
            let conn = Connection::open_with_flags(&fresh, bulk)
                .map_err(|error| open_error(&fresh, error))?;
            catalog::ensure_schema(&conn, &fresh)?;
            // Statement by statement, not one transaction: the new file is only moved into
            // place once it is complete, and a bulk read that meets a damaged file must leave
            // the connection usable to read that kind folder by folder.
            let report = load_all(&conn, &fresh, &root, &mut loaded)?;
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
        let mut registry = Self::open_inner(root, Access::ReadWrite, Some(guard))?;
        loaded.append(&mut registry.warnings);
        registry.warnings = loaded;
        Ok((registry, report))
    }

    fn open_inner(root: PathBuf, access: Access, guard: Option<OpenGuard>) -> Result<Self> {
        let db = RegistryLayout::new(&root).db();
        let conn = match access {
            Access::Snapshot => Connection::open_in_memory_with_flags(config(access)?),
            Access::ReadWrite | Access::ReadOnly => {
                Connection::open_with_flags(&db, config(access)?)
            }
        }
        .map_err(|error| open_error(&db, error))?;
        confine(&conn, &root, &db)?;
        let mut registry = Self {
            conn,
            root,
            db,
            access,
            predictions_live: false,
            warnings: Vec::new(),
            _guard: guard,
        };
        registry.prepare(access)?;
        Ok(registry)
    }

    /// Brings the catalog to this build's schema (a writer) or checks it answers (a reader).
    /// Constant cost for a catalog of this schema: one read of its settings, and the
    /// `predictions` view written again only when the registry was moved. A new catalog over
    /// existing folders, and one of schema 1, are filled from the files once.
    fn prepare(&mut self, access: Access) -> Result<()> {
        let (conn, db, root, warnings) = (&self.conn, &self.db, &self.root, &mut self.warnings);
        let here = root.to_string_lossy();
        match access {
            Access::ReadWrite => {
                match catalog::ensure_schema(conn, db)? {
                    SchemaState::Fresh | SchemaState::Legacy => {
                        load_rows(conn, db, root, warnings)?;
                    }
                    SchemaState::Current => {
                        let meta = catalog::read_meta(conn, db)?;
                        if meta.views_root.as_deref() != Some(here.as_ref()) {
                            // Moved: the view names the old place.
                            catalog::store_predictions_views(
                                conn,
                                db,
                                root,
                                meta.predictions_live,
                            )?;
                        }
                    }
                }
                self.predictions_live = catalog::read_meta(conn, db)?.predictions_live;
                deploy::sync_deployments(conn, db, root, warnings)?;
                crate::alias::sync_aliases(conn, db, root, warnings)?;
            }
            Access::Snapshot => {
                catalog::ensure_schema(conn, db)?;
            }
            Access::ReadOnly => {
                let meta = catalog::read_meta(conn, db)?;
                let found = meta
                    .schema_version
                    .clone()
                    .unwrap_or_else(|| "none".to_owned());
                if found == catalog::LEGACY_SCHEMA_VERSION.to_string() {
                    warnings.push(RegistryWarning::LegacyCatalog {
                        db: db.clone(),
                        schema: found,
                    });
                    return self.write_legacy_views();
                }
                catalog::check_version(db, found)?;
                if meta.contract.as_deref() != Some(views::contract_fingerprint().as_str()) {
                    return Err(RegistryError::NeedsWriter {
                        path: db.clone(),
                        reason: "its result tables were made for another column contract"
                            .to_owned(),
                    });
                }
                self.predictions_live = meta.predictions_live;
                if meta.views_root.as_deref() != Some(here.as_ref()) {
                    // Moved: this connection's own views over the new place.
                    let sql = views::predictions_views_sql(root, meta.predictions_live, true);
                    conn.execute_batch(&sql)
                        .map_err(db_error(db, "write the views for the moved registry"))?;
                }
            }
        }
        Ok(())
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

    pub(crate) fn writable(&self, what: &str) -> Result<()> {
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
}

/// Confines every SQL statement of this connection to the registry's own files: DuckDB's
/// external access is switched off except below the registry root (its run folders, suit
/// evaluations and the catalog itself), and the configuration is locked so that no statement
/// can switch it back. So `read_text('keys/lab.key')`, `read_csv('/etc/passwd')` or
/// `glob('/etc/*')` are refused with DuckDB's permission error: the lab's keys live outside
/// the registry (`keys/` beside it), and nothing else on the machine is reachable through SQL.
fn confine(conn: &Connection, root: &Path, db: &Path) -> Result<()> {
    let mut root = root.to_string_lossy().into_owned();
    if !root.ends_with('/') {
        root.push('/');
    }
    // The views name their files by a glob of the root with glob characters escaped
    // (`[[]copy]` for `[copy]`): DuckDB checks that text too, so both spellings are allowed.
    let mut allowed = vec![crate::views::sql_string(&root)];
    let escaped = crate::views::glob_escape(&root);
    if escaped != root {
        allowed.push(crate::views::sql_string(&escaped));
    }
    let sql = format!(
        "SET allowed_directories = [{}]; SET enable_external_access = false; SET lock_configuration = true;",
        allowed.join(", ")
    );
    conn.execute_batch(&sql)
        .map_err(db_error(db, "confine SQL to the registry's files"))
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
        // DuckDB starts 4 × cores threads for asynchronous (remote) I/O at every open, 8 on
        // two cores and 64 on sixteen; the registry reads local files only, and DuckDB's
        // regular workers run any asynchronous task when there is no such thread.
        .and_then(|config| config.with("async_threads", "0"))
        .map_err(|error| config_error(Path::new(DB_FILE), error))
}

fn config_error(db: &Path, error: duckdb::Error) -> RegistryError {
    RegistryError::Db {
        path: db.to_path_buf(),
        what: "configure DuckDB".to_owned(),
        message: error.to_string(),
    }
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
        let runs = RegistryLayout::new(root).runs();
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
