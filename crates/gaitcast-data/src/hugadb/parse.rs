//! Reading a raw file: the header, one row of 39 integers per sample, the cells that cannot be
//! read (kept as placeholders for [`repair`](super::repair)) and a last line cut mid-write.

use super::{ACTIVITIES, ACTIVITY, COLUMNS, LEFT_THIGH, RIGHT_THIGH};
use crate::error::DataError;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Activity code stored for a sample whose `act` cell could not be read (not an integer, or not
/// one of HuGaDB's codes). It is none of the classes, so the sample is excluded; the manifest
/// names it `unreadable` where it occurs.
pub const UNREADABLE_ACTIVITY: u16 = 0;

/// Why a single cell was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CellDefect {
    /// Not an integer (`12.5`, `abc`, …).
    NotInteger,
    /// An integer outside int16 in a sensor column (0..36).
    OutOfRange,
    /// An integer in `act` that is not one of [`ACTIVITIES`].
    UnknownActivity,
}

impl CellDefect {
    pub(super) fn describe(self) -> &'static str {
        match self {
            CellDefect::NotInteger => "not an integer",
            CellDefect::OutOfRange => "outside int16",
            CellDefect::UnknownActivity => "not a HuGaDB activity code",
        }
    }
}

/// One cell that [`parse_text`] could not read. Its value in [`RawFile::rows`] is a placeholder
/// (0 in a sensor column, [`UNREADABLE_ACTIVITY`] in `act`) until [`repair`](super::repair) decides.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BadCell {
    /// Index into [`RawFile::rows`].
    pub row: usize,
    /// Line of the file (1-based).
    pub line: usize,
    /// Column index (0..39).
    pub column: usize,
    /// The cell's text, truncated to 40 characters.
    pub text: String,
    pub defect: CellDefect,
}

/// A last line that ended the file mid-row (fewer than 39 cells and no final newline: a
/// recording cut while it was being written). It is dropped; the rows before it are kept.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DroppedLine {
    pub line: usize,
    /// Cells it had.
    pub cells: usize,
}

/// One raw file, parsed: the rows as they are, and the activity codes.
#[derive(Debug, Clone)]
pub struct RawFile {
    pub path: PathBuf,
    /// `rows[i][c]`: sample i, column c (0..39).
    pub rows: Vec<[i32; COLUMNS]>,
    /// `lines[i]`: the file line (1-based) of `rows[i]`, for findings.
    pub lines: Vec<usize>,
    /// Cells that could not be read, in file order.
    pub bad_cells: Vec<BadCell>,
    /// The cut last line, if there was one.
    pub dropped_last_line: Option<DroppedLine>,
}

impl RawFile {
    /// Raw samples per activity code.
    pub fn label_counts(&self) -> BTreeMap<u16, usize> {
        let mut m = BTreeMap::new();
        for r in &self.rows {
            *m.entry(r[ACTIVITY] as u16).or_insert(0) += 1;
        }
        m
    }

    pub(super) fn column(&self, c: usize) -> Vec<f64> {
        self.rows.iter().map(|r| r[c] as f64).collect()
    }
}

/// Whether the conversion reads column `c`: per thigh, acc x and z (the tilt) and the three
/// gyroscope axes (gyro y is the rate; x and z enter the defect check), and `act`. Shank, foot
/// and EMG columns and the thighs' acc y are not used, so a bad cell there changes nothing.
pub fn column_used(c: usize) -> bool {
    c == ACTIVITY
        || [RIGHT_THIGH, LEFT_THIGH]
            .iter()
            .any(|&b| c == b || c == b + 2 || (b + 3..b + 6).contains(&c))
}

/// Parses one raw file. A structural defect rejects the file with its path and line number;
/// a bad cell does not (see [`parse_text`]).
pub fn parse_file(path: &Path) -> Result<RawFile, DataError> {
    let text = std::fs::read_to_string(path).map_err(|e| DataError::io(path, e))?;
    parse_text(path, &text)
}

/// Parses the text of a raw file (`path` is used in errors only).
///
/// Structural defects reject the file: a missing or wrong header, a row with the wrong number of
/// cells, no samples. One exception: a last line with fewer than 39 cells and no final newline
/// (the recording was cut mid-write) is dropped and reported in
/// [`RawFile::dropped_last_line`]; a short row followed by a newline or by more rows stays an
/// error, since nothing says which cells are missing.
///
/// A cell that cannot be read (not an integer; a sensor value outside int16; an `act` value that
/// is not a HuGaDB code) does not reject the file: it is listed in [`RawFile::bad_cells`] with a
/// placeholder value, and [`repair`](super::repair) decides what to do with it.
pub fn parse_text(path: &Path, text: &str) -> Result<RawFile, DataError> {
    let err = |line: usize, message: String| DataError::Parse {
        path: path.to_path_buf(),
        line,
        message,
    };
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim_end_matches('\r')))
        .peekable();
    for (expect, what) in [
        ("#Activity", "activity list"),
        ("#ActivityID", "activity ids"),
        ("#Date", "date"),
    ] {
        match lines.next() {
            Some((_, l)) if l.split_whitespace().next() == Some(expect) => {}
            Some((n, l)) => {
                return Err(err(
                    n,
                    format!(
                        "expected the {what} header `{expect} …`, found {:?}",
                        truncate(l)
                    ),
                ));
            }
            None => return Err(err(1, format!("file ends before the {what} header"))),
        }
    }
    match lines.next() {
        Some((n, l)) => {
            let names: Vec<&str> = l.split_whitespace().collect();
            if names.len() != COLUMNS || names[0] != "acc_rf_x" || names[ACTIVITY] != "act" {
                return Err(err(
                    n,
                    format!(
                        "expected {COLUMNS} column names from acc_rf_x to act, found {}",
                        names.len()
                    ),
                ));
            }
        }
        None => return Err(err(4, "file ends before the column names".into())),
    }
    let ends_with_newline = text.ends_with('\n');
    let mut rows = Vec::new();
    let mut row_lines = Vec::new();
    let mut bad_cells = Vec::new();
    let mut dropped_last_line = None;
    while let Some((n, line)) = lines.next() {
        if line.trim().is_empty() {
            continue;
        }
        let cells: Vec<&str> = line
            .split('\t')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .collect();
        if cells.len() != COLUMNS {
            let last = lines.peek().is_none();
            if last && !ends_with_newline && cells.len() < COLUMNS {
                dropped_last_line = Some(DroppedLine {
                    line: n,
                    cells: cells.len(),
                });
                break;
            }
            return Err(err(
                n,
                format!(
                    "{} columns, expected {COLUMNS} (truncated or malformed row)",
                    cells.len()
                ),
            ));
        }
        let index = rows.len();
        let mut row = [0i32; COLUMNS];
        for (c, cell) in cells.iter().enumerate() {
            let defect = match cell.parse::<i32>() {
                Err(_) => Some(CellDefect::NotInteger),
                Ok(v) if c < 36 && !(i16::MIN as i32..=i16::MAX as i32).contains(&v) => {
                    Some(CellDefect::OutOfRange)
                }
                Ok(v) if c == ACTIVITY && !ACTIVITIES.iter().any(|(k, _)| *k as i32 == v) => {
                    Some(CellDefect::UnknownActivity)
                }
                Ok(v) => {
                    row[c] = v;
                    None
                }
            };
            if let Some(defect) = defect {
                if c == ACTIVITY {
                    row[c] = UNREADABLE_ACTIVITY as i32;
                }
                bad_cells.push(BadCell {
                    row: index,
                    line: n,
                    column: c,
                    text: truncate(cell),
                    defect,
                });
            }
        }
        rows.push(row);
        row_lines.push(n);
    }
    if rows.is_empty() {
        return Err(err(5, "no samples after the header".into()));
    }
    Ok(RawFile {
        path: path.to_path_buf(),
        rows,
        lines: row_lines,
        bad_cells,
        dropped_last_line,
    })
}

fn truncate(s: &str) -> String {
    s.chars().take(40).collect()
}

/// The column's name as the file's header spells it (`acc_rt_x`, `gyro_ls_z`, `EMG_r`, `act`).
pub fn column_name(c: usize) -> String {
    const SENSORS: [&str; 6] = ["rf", "rs", "rt", "lf", "ls", "lt"];
    const AXES: [(&str, &str); 6] = [
        ("acc", "x"),
        ("acc", "y"),
        ("acc", "z"),
        ("gyro", "x"),
        ("gyro", "y"),
        ("gyro", "z"),
    ];
    match c {
        0..=35 => {
            let (kind, axis) = AXES[c % 6];
            format!("{kind}_{}_{axis}", SENSORS[c / 6])
        }
        36 => "EMG_r".into(),
        37 => "EMG_l".into(),
        _ => "act".into(),
    }
}

/// The sensor a column belongs to, as findings name it.
pub(super) fn sensor_of(c: usize) -> &'static str {
    const SENSORS: [&str; 6] = [
        "right_foot",
        "right_shin",
        "right_thigh",
        "left_foot",
        "left_shin",
        "left_thigh",
    ];
    match c {
        0..=35 => SENSORS[c / 6],
        36 | 37 => "emg",
        _ => "labels",
    }
}
