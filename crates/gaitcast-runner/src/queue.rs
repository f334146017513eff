//! A queue of experiments on disk, drained by workers.
//!
//! `gaitcast queue add experiments/*.yaml` validates each spec and appends it to
//! `registry/queue/` (one file per experiment, named by a counter so the order is kept);
//! `gaitcast worker --jobs N` plans each queued experiment and executes its pending runs.
//! Several workers may drain one queue at once: runs are claimed one by one (see
//! [`crate::runner`]), so no run is computed twice.

use crate::error::RunnerError;
use crate::runner::{Event, Summary, Workspace, execute_pending, plan};
use std::path::{Path, PathBuf};

fn queue_dir(ws: &Workspace) -> PathBuf {
    ws.registry.join("queue")
}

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
    let dir = queue_dir(ws);
    std::fs::create_dir_all(&dir).map_err(|e| RunnerError::io(&dir, e))?;
    let next = list(ws)?.len();
    let stamp = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    let file = dir.join(format!("{stamp:024}-{next:04}.path"));
    let abs = std::fs::canonicalize(spec).map_err(|e| RunnerError::io(spec, e))?;
    std::fs::write(&file, abs.to_string_lossy().as_bytes())
        .map_err(|e| RunnerError::io(&file, e))?;
    Ok((planned.runs.len(), planned.pending().len()))
}

/// The queued experiments, oldest first.
pub fn list(ws: &Workspace) -> Result<Vec<Queued>, RunnerError> {
    let dir = queue_dir(ws);
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Ok(Vec::new());
    };
    let mut files: Vec<PathBuf> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "path"))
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

/// Drains the queue: each experiment is planned and its pending runs executed; an experiment
/// leaves the queue once none of its runs is pending. Returns per-experiment summaries.
pub fn drain(
    ws: &Workspace,
    jobs: usize,
    on_event: &(dyn Fn(Event<'_>) + Sync),
) -> Result<Vec<(PathBuf, Summary)>, RunnerError> {
    let mut out = Vec::new();
    for q in list(ws)? {
        let planned = plan(ws, &q.spec)?;
        let summary = execute_pending(ws, &planned, jobs, on_event)?;
        if summary.skipped == 0 {
            let _ = std::fs::remove_file(&q.file);
        }
        out.push((q.spec, summary));
    }
    Ok(out)
}
