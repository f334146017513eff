//! Repairing the bad cells of a parsed file: fill or exclude per run of cells, and one finding
//! for each run and for a dropped last line.

use super::parse::sensor_of;
use super::{
    ACTIVITY, BadCell, COLUMNS, ImportOptions, Processing, RawFile, column_name, column_used,
};
use crate::manifest::Finding;

/// A raw file after [`repair`]: every used sensor cell holds a value, and the samples that must
/// not be trained on or scored are marked.
#[derive(Debug, Clone)]
pub struct Repaired {
    /// The file with its used bad cells filled (unused ones keep their placeholder 0).
    pub raw: RawFile,
    /// `excluded[i]`: raw sample i lies in a long sensor gap or has an unreadable label.
    pub excluded: Vec<bool>,
    /// One finding per run of consecutive bad cells in one column, and one for a dropped line.
    pub findings: Vec<Finding>,
}

/// Decides what to do with every bad cell of `raw` ([`RawFile::bad_cells`]), per run of
/// consecutive bad rows in one column:
///
/// - **Unused column** ([`column_used`] false): nothing; action `ignored-unused-column`. The
///   imported sequence is the one the clean file gives.
/// - **Used sensor column, run of at most `opts.max_repair_gap` samples** (3 by default, 50 ms
///   at 60 Hz: about a tenth of a stance phase, short against the 12 Hz anti-alias cutoff): the
///   cells are filled from the neighbouring valid samples of that column, so the samples stay
///   scored. With [`Processing::ZeroPhase`] by linear interpolation (action `interpolated`);
///   with [`Processing::Causal`] by holding the last valid value (action `held-last-value`),
///   since interpolation would read a sample from the future, and a suit that loses a sample can
///   only hold. At a file's edge the one valid neighbour is held; in causal mode a run at the
///   file's start (nothing valid before it) is excluded as well, since its fill came from later.
/// - **Used sensor column, longer run**: filled the same way, so time stays continuous and the
///   filters see no step, but the run's samples are marked excluded (action
///   `samples-excluded`): an output sample whose label comes from one of them is
///   [`Label::Excluded`](crate::schema::Label::Excluded), never a target and never scored.
/// - **`act`**: a label cannot be interpolated; the sample's activity is
///   [`UNREADABLE_ACTIVITY`](super::UNREADABLE_ACTIVITY) and it is excluded (action `samples-excluded`).
///
/// Each finding's `samples` counts the raw samples of its run; its detail names the file, the
/// lines, the column and the first cell's text.
pub fn repair(raw: &RawFile, opts: &ImportOptions) -> Repaired {
    let n = raw.rows.len();
    let mut out = raw.clone();
    let mut excluded = vec![false; n];
    let mut findings = Vec::new();
    let file = raw
        .path
        .file_name()
        .map(|f| f.to_string_lossy().to_string())
        .unwrap_or_default();
    let mut cells: Vec<&BadCell> = raw.bad_cells.iter().collect();
    cells.sort_by_key(|b| (b.column, b.row));
    let mut i = 0;
    while i < cells.len() {
        // A run: consecutive rows in one column.
        let mut j = i + 1;
        while j < cells.len()
            && cells[j].column == cells[i].column
            && cells[j].row == cells[j - 1].row + 1
        {
            j += 1;
        }
        let (first, last) = (cells[i], cells[j - 1]);
        let c = first.column;
        let len = j - i;
        let action = if !column_used(c) {
            "ignored-unused-column"
        } else if c == ACTIVITY {
            excluded[first.row..=last.row].fill(true);
            "samples-excluded"
        } else {
            let before = first.row.checked_sub(1);
            let after = (last.row + 1 < n).then_some(last.row + 1);
            let value = |r: usize| raw.rows[r][c] as f64;
            for r in first.row..=last.row {
                let v = match (before, after, opts.processing) {
                    (Some(b), Some(a), Processing::ZeroPhase) => {
                        let w = (r - b) as f64 / (a - b) as f64;
                        value(b) + w * (value(a) - value(b))
                    }
                    (Some(b), _, _) => value(b),
                    (None, Some(a), _) => value(a),
                    (None, None, _) => 0.0,
                };
                out.rows[r][c] = v.round() as i32;
            }
            // In causal mode a run at the file's start could only be filled from the future:
            // its samples are excluded whatever its length.
            let future_only = before.is_none() && opts.processing == Processing::Causal;
            if len > opts.max_repair_gap || before.is_none() && after.is_none() || future_only {
                excluded[first.row..=last.row].fill(true);
                "samples-excluded"
            } else if opts.processing == Processing::Causal {
                "held-last-value"
            } else {
                "interpolated"
            }
        };
        let lines = if len == 1 {
            format!("line {}", first.line)
        } else {
            format!("lines {}-{}", first.line, last.line)
        };
        findings.push(Finding {
            sensor: sensor_of(c).to_string(),
            kind: "bad-cell".to_string(),
            detail: format!(
                "{file} {lines}, column {}: {len} unreadable cell{} (first {:?}: {})",
                column_name(c),
                if len == 1 { "" } else { "s" },
                first.text,
                first.defect.describe()
            ),
            action: action.to_string(),
            samples: Some(len),
        });
        i = j;
    }
    if let Some(d) = &raw.dropped_last_line {
        findings.push(Finding {
            sensor: "file".to_string(),
            kind: "truncated-last-line".to_string(),
            detail: format!(
                "{file} line {}: {} of {COLUMNS} cells and no final newline (cut mid-write)",
                d.line, d.cells
            ),
            action: "line-dropped".to_string(),
            samples: Some(1),
        });
    }
    Repaired {
        raw: out,
        excluded,
        findings,
    }
}
