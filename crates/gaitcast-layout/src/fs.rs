//! Committing files and folders: temporary name, fsync, rename, fsync of the parent folder.
//!
//! Invariant: a path that any reader may open is only ever created or replaced by a rename of a
//! fully written, fsynced file or folder, followed by an fsync of the folder that holds it, so
//! after a crash it holds the old bytes or the new ones. Temporary names start with a dot and
//! carry the process id and a per-process counter, so concurrent writers never share one and
//! listings that skip dot-names never see one.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// A file-system step that failed, with the path and what was being done.
#[derive(Debug, thiserror::Error)]
#[error("{what} {}: {source}", path.display())]
pub struct LayoutError {
    /// The file or folder the step was about.
    pub path: PathBuf,
    /// What was being done (`write`, `rename into place`, …).
    pub what: &'static str,
    /// The operating system's error.
    #[source]
    pub source: std::io::Error,
}

/// This crate's result type.
pub type Result<T> = std::result::Result<T, LayoutError>;

fn err<'a>(path: &'a Path, what: &'static str) -> impl FnOnce(std::io::Error) -> LayoutError + 'a {
    move |source| LayoutError {
        path: path.to_path_buf(),
        what,
        source,
    }
}

/// A temporary sibling of `path`: `.<name>.tmp-<pid>-<n>`, unique per process and call.
pub fn temporary_sibling(path: &Path) -> PathBuf {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let name = path
        .file_name()
        .map(|name| name.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(
        ".{name}.tmp-{}-{}",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    ))
}

/// Makes the entries of `dir` (a create, a rename, a removal inside it) durable.
pub fn sync_dir(dir: &Path) -> Result<()> {
    // Opening a folder read-only and fsyncing it is how POSIX makes its entries durable; on
    // platforms that cannot open folders this is a no-op.
    match std::fs::File::open(dir) {
        Ok(handle) => handle.sync_all().map_err(err(dir, "fsync folder")),
        Err(_) if cfg!(windows) => Ok(()),
        Err(source) => Err(LayoutError {
            path: dir.to_path_buf(),
            what: "open folder to fsync",
            source,
        }),
    }
}

fn parent_of(path: &Path) -> &Path {
    match path.parent() {
        Some(parent) if !parent.as_os_str().is_empty() => parent,
        _ => Path::new("."),
    }
}

/// Writes `bytes` to `path` atomically and durably: a temporary sibling, written and fsynced,
/// renamed over `path`, then the folder fsynced. The folder must exist. On failure the
/// temporary file is removed and `path` keeps what it held.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = temporary_sibling(path);
    let result = (|| {
        let mut file = std::fs::File::create(&tmp).map_err(err(&tmp, "create"))?;
        file.write_all(bytes).map_err(err(&tmp, "write"))?;
        file.sync_all().map_err(err(&tmp, "fsync"))?;
        drop(file);
        std::fs::rename(&tmp, path).map_err(err(path, "rename into place"))?;
        sync_dir(parent_of(path))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Fsyncs every file and folder below `dir`, then `dir` itself: what a folder needs before the
/// rename that publishes it.
pub fn sync_tree(dir: &Path) -> Result<()> {
    let entries = std::fs::read_dir(dir).map_err(err(dir, "list"))?;
    for entry in entries {
        let entry = entry.map_err(err(dir, "list"))?;
        let path = entry.path();
        let kind = entry.file_type().map_err(err(&path, "stat"))?;
        if kind.is_dir() {
            sync_tree(&path)?;
        } else if kind.is_file() {
            std::fs::File::open(&path)
                .and_then(|file| file.sync_all())
                .map_err(err(&path, "fsync"))?;
        }
    }
    sync_dir(dir)
}

/// Publishes a fully written folder: fsyncs everything in `staged`, renames it to `target`
/// (which must not exist, or be an empty folder), and fsyncs the parent of `target`.
pub fn commit_dir(staged: &Path, target: &Path) -> Result<()> {
    sync_tree(staged)?;
    std::fs::rename(staged, target).map_err(err(target, "rename folder into place"))?;
    sync_dir(parent_of(target))
}

/// Appends one line to an append-only log durably (creating it if needed): the line is written
/// with its newline in one `write` call and the file fsynced. A reader must tolerate a torn
/// last line (a crash mid-append); every earlier line is whole.
pub fn append_line(path: &Path, line: &str) -> Result<()> {
    let created = !path.exists();
    if !created {
        drop_torn_tail(path)?;
    }
    let mut file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .map_err(err(path, "open for append"))?;
    let mut bytes = line.trim_end_matches('\n').as_bytes().to_vec();
    bytes.push(b'\n');
    file.write_all(&bytes).map_err(err(path, "append"))?;
    file.sync_all().map_err(err(path, "fsync"))?;
    if created {
        sync_dir(parent_of(path))?;
    }
    Ok(())
}

/// Cuts a last line that lacks its newline (an append a crash cut short, never a whole
/// record) so that the next append starts on a line of its own.
fn drop_torn_tail(path: &Path) -> Result<()> {
    use std::io::{Read, Seek, SeekFrom};
    let mut file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(path)
        .map_err(err(path, "open"))?;
    let len = file.metadata().map_err(err(path, "stat"))?.len();
    if len == 0 {
        return Ok(());
    }
    let mut last = [0u8; 1];
    file.seek(SeekFrom::Start(len - 1))
        .and_then(|_| file.read_exact(&mut last))
        .map_err(err(path, "read"))?;
    if last[0] == b'\n' {
        return Ok(());
    }
    let mut text = Vec::new();
    file.seek(SeekFrom::Start(0))
        .and_then(|_| file.read_to_end(&mut text))
        .map_err(err(path, "read"))?;
    let keep = text.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    file.set_len(keep as u64)
        .map_err(err(path, "cut a torn last line"))?;
    file.sync_all().map_err(err(path, "fsync"))
}

/// Opens (creating) the lock file `path` and takes its exclusive lock, waiting for any other
/// holder, in this process or another; the lock is released when the returned file drops. How
/// the registry's per-suit sequence and the lab's timestamp counter are numbered one at a time.
pub fn lock_exclusive(path: &Path) -> Result<std::fs::File> {
    let lock = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(path)
        .map_err(err(path, "open the lock"))?;
    lock.lock().map_err(err(path, "lock"))?;
    Ok(lock)
}

/// Creates `dir` and its missing parents.
pub fn create_dir_all(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(err(dir, "create folder"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn write_atomic_replaces_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("a.json");
        write_atomic(&path, b"one").expect("first");
        write_atomic(&path, b"two").expect("second");
        assert_eq!(std::fs::read(&path).expect("read"), b"two");
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .expect("list")
            .map(|e| e.expect("entry").file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("a.json")]);
    }

    #[test]
    fn write_atomic_into_a_missing_folder_names_the_path_and_keeps_nothing() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("missing").join("a.json");
        let error = write_atomic(&path, b"x").expect_err("no folder");
        assert!(error.to_string().contains("missing"), "{error}");
        assert!(!dir.path().join("missing").exists());
    }

    #[test]
    fn commit_dir_publishes_a_staged_folder_whole() {
        let dir = tempfile::tempdir().expect("tempdir");
        let staged = dir.path().join(".tmp-run");
        std::fs::create_dir_all(staged.join("model")).expect("mkdir");
        std::fs::write(staged.join("run.json"), b"{}").expect("write");
        std::fs::write(staged.join("model").join("w.bin"), b"w").expect("write");
        let target = dir.path().join("run");
        commit_dir(&staged, &target).expect("commit");
        assert!(!staged.exists());
        assert_eq!(
            std::fs::read(target.join("model").join("w.bin")).expect("read"),
            b"w"
        );
    }

    #[test]
    fn commit_dir_refuses_to_replace_a_non_empty_folder() {
        let dir = tempfile::tempdir().expect("tempdir");
        let staged = dir.path().join(".tmp");
        let target = dir.path().join("done");
        std::fs::create_dir_all(&staged).expect("mkdir");
        std::fs::create_dir_all(&target).expect("mkdir");
        std::fs::write(target.join("run.json"), b"finished").expect("write");
        std::fs::write(staged.join("run.json"), b"again").expect("write");
        commit_dir(&staged, &target).expect_err("a finished folder is never replaced");
        assert_eq!(
            std::fs::read(target.join("run.json")).expect("read"),
            b"finished"
        );
    }

    #[test]
    fn append_line_drops_a_torn_last_line_first() {
        let dir = tempfile::tempdir().expect("tempdir");
        let log = dir.path().join("log.jsonl");
        std::fs::write(&log, "{\"a\":1}\n{\"a\":2, \"cut").expect("a torn log");
        append_line(&log, "{\"a\":3}").expect("append");
        assert_eq!(
            std::fs::read_to_string(&log).expect("read"),
            "{\"a\":1}\n{\"a\":3}\n"
        );
    }

    #[test]
    fn append_line_keeps_earlier_lines() {
        let dir = tempfile::tempdir().expect("tempdir");
        let log = dir.path().join("log.jsonl");
        append_line(&log, "{\"a\":1}").expect("first");
        append_line(&log, "{\"a\":2}\n").expect("second");
        assert_eq!(
            std::fs::read_to_string(&log).expect("read"),
            "{\"a\":1}\n{\"a\":2}\n"
        );
    }
}
