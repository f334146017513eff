//! A queue of experiments on disk, drained by workers.
//!
//! `gaitcast queue add experiments/*.yaml` validates each spec and appends it to
//! `registry/queue/` (one file per experiment, named by a counter so the order is kept);
//! `gaitcast worker --jobs N` plans each queued experiment and executes its pending runs.
//! Several workers may drain one queue at once: runs are claimed one by one (see
//! [`crate::runner`]), so no run is computed twice.

use crate::error::RunnerError;
use crate::runner::{OnProgress, Summary, Workspace, execute_pending, layout_error, plan};
use gaitcast_layout::fs;
use std::path::{Path, PathBuf};

/// The extension of a queue entry; each holds the absolute path of one spec.
const ENTRY_EXTENSION: &str = "path";

/// One queued experiment.
#[derive(Debug, Clone, PartialEq)]
pub struct Queued {
    pub file: PathBuf,
    pub spec: PathBuf,
}

/// Validates and plans `spec` (so a broken spec never enters the queue), then queues it.
/// Returns the number of runs it plans and how many are pending.
pub fn add(ws: &Workspace, spec: &Path) -> Result<(usize, usize), RunnerError> {
    let planned = plan(ws, spec)?;
    let abs = std::fs::canonicalize(spec).map_err(|e| RunnerError::io(spec, e))?;
    enqueue(ws, &abs)?;
    Ok((planned.runs.len(), planned.pending().len()))
}

/// Appends the spec at `abs` to the queue, after everything queued before it; returns the
/// entry's file.
fn enqueue(ws: &Workspace, abs: &Path) -> Result<PathBuf, RunnerError> {
    let dir = ws.layout().queue();
    fs::create_dir_all(&dir).map_err(layout_error)?;
    let next = list(ws)?.len();
    let stamp = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    let file = dir.join(format!("{stamp:024}-{next:04}.{ENTRY_EXTENSION}"));
    // Written whole under a temporary dot-name and renamed: a worker listing the queue never
    // reads half a path.
    fs::write_atomic(&file, abs.to_string_lossy().as_bytes()).map_err(layout_error)?;
    Ok(file)
}

/// The queued experiments, oldest first.
pub fn list(ws: &Workspace) -> Result<Vec<Queued>, RunnerError> {
    let dir = ws.layout().queue();
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Ok(Vec::new());
    };
    let mut files: Vec<PathBuf> = entries
        .flatten()
        .filter(|e| !e.file_name().to_string_lossy().starts_with('.'))
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == ENTRY_EXTENSION))
        .collect();
    files.sort();
    files
        .into_iter()
        .map(|file| {
            let spec = std::fs::read_to_string(&file).map_err(|e| RunnerError::io(&file, e))?;
            Ok(Queued {
                file,
                spec: PathBuf::from(spec.trim()),
            })
        })
        .collect()
}

/// What draining did to one queued experiment.
#[derive(Debug)]
pub struct Drained {
    pub spec: PathBuf,
    /// The execution summary, or why the entry could not be planned (it stays queued and the
    /// other entries are drained).
    pub result: Result<Summary, RunnerError>,
}

/// Drains the queue: each experiment is planned and its pending runs executed; an experiment
/// leaves the queue once none of its runs is pending. An entry that cannot be planned (its spec
/// was deleted or broken since it was queued, its data is missing) is reported and left in the
/// queue; it never stops the others.
pub fn drain(
    ws: &Workspace,
    jobs: usize,
    on_event: &OnProgress<'_>,
) -> Result<Vec<Drained>, RunnerError> {
    let mut out = Vec::new();
    for q in list(ws)? {
        let result =
            plan(ws, &q.spec).and_then(|planned| execute_pending(ws, &planned, jobs, on_event));
        if let Ok(summary) = &result
            && summary.skipped == 0
        {
            let _ = std::fs::remove_file(&q.file);
        }
        out.push(Drained {
            spec: q.spec,
            result,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn workspace() -> (tempfile::TempDir, Workspace) {
        let dir = tempfile::tempdir().expect("tempdir");
        let ws = Workspace::at(dir.path());
        (dir, ws)
    }

    #[test]
    fn an_empty_or_missing_queue_lists_nothing() {
        let (_dir, ws) = workspace();
        assert_eq!(list(&ws).expect("list"), Vec::new());
    }

    #[test]
    fn entries_keep_their_order_and_name_their_spec() {
        let (_dir, ws) = workspace();
        let specs = ["/x/b.yaml", "/x/a.yaml", "/x/c.yaml"];
        let files: Vec<PathBuf> = specs
            .iter()
            .map(|spec| enqueue(&ws, Path::new(spec)).expect("enqueue"))
            .collect();
        let queued = list(&ws).expect("list");
        assert_eq!(
            queued,
            files
                .iter()
                .zip(specs)
                .map(|(file, spec)| Queued {
                    file: file.clone(),
                    spec: PathBuf::from(spec),
                })
                .collect::<Vec<_>>(),
            "oldest first, whatever the spec names"
        );
        for file in &files {
            assert_eq!(file.parent(), Some(ws.layout().queue().as_path()));
        }
    }

    #[test]
    fn temporaries_and_other_files_are_not_entries() {
        let (_dir, ws) = workspace();
        let file = enqueue(&ws, Path::new("/x/a.yaml")).expect("enqueue");
        let dir = ws.layout().queue();
        // What a writer killed mid-write leaves, and files that are not queue entries.
        std::fs::write(dir.join(".0001-0001.path.tmp-1-0"), "/x/half").expect("write");
        std::fs::write(dir.join(".hidden.path"), "/x/hidden.yaml").expect("write");
        std::fs::write(dir.join("notes.txt"), "/x/notes.yaml").expect("write");
        let queued = list(&ws).expect("list");
        assert_eq!(
            queued,
            vec![Queued {
                file,
                spec: PathBuf::from("/x/a.yaml"),
            }]
        );
    }

    #[test]
    fn a_spec_that_does_not_plan_is_never_queued() {
        let (dir, ws) = workspace();
        let spec = dir.path().join("broken.yaml");
        std::fs::write(&spec, "name: broken\nmodels: [\n").expect("write");
        assert!(add(&ws, &spec).is_err());
        assert_eq!(list(&ws).expect("list"), Vec::new());
        assert!(!ws.layout().queue().exists());
    }
}
