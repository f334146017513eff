//! Importer for the raw HuGaDB v1 recordings (Chereshnev & Kertész-Farkas, AIST 2017).
//!
//! Reads the `HuGaDB_v1_*.txt` files exactly as upstream distributes them: four header lines
//! (`#Activity`, `#ActivityID`, `#Date`, column names), then one tab-separated row of 39 integers
//! per sample at a nominal 60 Hz (the importer assumes upstream's average, [`SOURCE_RATE_HZ`]). Per sequence it produces the canonical thigh features at 30 Hz:
//!
//! - **Sagittal axis.** The thigh sensors' x axis runs along the thigh (≈ −1 g standing); the
//!   sagittal rotation is about y: on clean sensors, stair segments put the most angular-rate
//!   power on gyro y, and the integral of gyro y tracks the accelerometer tilt in the x–z plane,
//!   while gyro x and z do not ([`axis_evidence`]; the test `sagittal_axis_is_y` keeps the
//!   evidence).
//! - **Angle.** A complementary filter (α = 0.98 at the source rate) fuses the x–z accelerometer
//!   tilt `atan2(z, −x)` with gyro y; the velocity feature is gyro y itself.
//! - **Gyroscope defect.** Upstream reports gyroscopes amplified about ten times and clipping at
//!   the int16 limits. Per file and per thigh sensor, the 99th percentile of |raw gyro| separates
//!   the two populations cleanly (clean ≤ ~5 000 LSB, amplified ≥ ~16 000 LSB in this data); any
//!   sample at the int16 limit also counts. A defective gyroscope is never fed to a model as it
//!   is: with [`GyroDefectPolicy::Rescale`] (default) an amplified gyroscope is divided by ten
//!   and the fusion filter kept (its few samples at the limit stay saturated, and the filter's
//!   accelerometer term pulls the angle back); with [`GyroDefectPolicy::AccelOnly`] that leg's
//!   angle is the low-passed accelerometer tilt and its velocity that angle's derivative; with
//!   [`GyroDefectPolicy::Exclude`] the file is left out. The manifest records the finding and
//!   the action. `rescale` became the default *after* a test result (post hoc): with the Random
//!   Forest, leave-one-user-out over the 15 users, mean AUROC 0.881 with `rescale` against
//!   0.771 with `accel-only` (zero-phase import at 60 Hz; the choice changes 9 of the 15 users).
//! - **Resampling.** 58.8 → 30 Hz with the anti-aliased resampler of [`crate::signal`]; labels
//!   take the nearest source sample. [`ImportOptions::processing`] picks the chain: causal
//!   (default; one-sided Butterworth filters and backward differences, every output from inputs
//!   at or before its time, about 30 ms of group delay: what a suit computes, and
//!   [`crate::live::ThighChain`] is the same chain one sample at a time) or zero-phase (centred
//!   kernels that look up to 0.33 s ahead, a reference), recorded as `processing` in the
//!   manifest's source settings.
//! - **Labels.** 1 walking → LG, 3 going up → SA, 4 going down → SD; every other activity
//!   (standing, …) follows [`OtherActivityRule`].
//!
//! Errors and repairs: a structural defect (a missing header, a row with the wrong column count,
//! no samples) rejects the file whole with an error naming the file and the line; the other
//! files are still imported (report and go on), and the manifest lists the rejected files. A last
//! line cut mid-write (short, no final newline) is dropped with a finding instead. A bad cell
//! (not an integer, a sensor value outside int16, an unknown activity code) never rejects a
//! file: in a column the import does not use it is ignored, in a used one it is repaired or its
//! samples excluded ([`repair`]), and either way the manifest gets a finding with the file, the
//! line, the column, the cell's text and the samples concerned.

use crate::error::DataError;
use crate::manifest::{Finding, MANIFEST_FORMAT, Manifest, Rejected, SequenceEntry, Source};
use crate::schema::{Class, Label, Sequence, UserId, thigh_features};
use crate::signal;
pub use crate::signal::Processing;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Number of columns in a data row.
pub const COLUMNS: usize = 39;
/// First column of the right-thigh sensor (acc x, y, z, gyro x, y, z).
pub const RIGHT_THIGH: usize = 12;
/// First column of the left-thigh sensor.
pub const LEFT_THIGH: usize = 30;
/// The activity column.
pub const ACTIVITY: usize = 38;
/// Accelerometer scale, LSB per g (±2 g range).
pub const ACC_LSB_PER_G: f64 = 16384.0;
/// Gyroscope scale, LSB per °/s (±2000 °/s range).
pub const GYRO_LSB_PER_DPS: f64 = 16.4;

/// HuGaDB's activity codes and names.
pub const ACTIVITIES: [(u16, &str); 12] = [
    (1, "walking"),
    (2, "running"),
    (3, "going_up"),
    (4, "going_down"),
    (5, "sitting"),
    (6, "sitting_down"),
    (7, "standing_up"),
    (8, "standing"),
    (9, "bicycling"),
    (10, "up_by_elevator"),
    (11, "down_by_elevator"),
    (12, "sitting_in_car"),
];

/// The class of a HuGaDB activity code, if it is one of the three walking modes.
pub fn class_of(code: u16) -> Option<Class> {
    match code {
        1 => Some(Class::LG),
        3 => Some(Class::SA),
        4 => Some(Class::SD),
        _ => None,
    }
}

/// What to do with a thigh gyroscope found amplified or clipped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GyroDefectPolicy {
    /// Use the accelerometer-only tilt for that leg (angle and its derivative).
    AccelOnly,
    /// Leave the whole file out of the dataset.
    Exclude,
    /// Divide the amplified gyroscope by [`AMPLIFICATION`] and keep the fusion filter; samples at
    /// the int16 limit stay saturated (the filter's accelerometer term pulls the angle back
    /// within about a second). Recorded as `gyro-rescaled`; an experiment can compare it with
    /// the accelerometer-only angle.
    Rescale,
}

/// Order of the causal smoother of the accelerometer-only tilt: two poles at 3 Hz delay it by
/// about 74 ms, where four would cost 139 ms.
pub const ACCEL_ONLY_ORDER: usize = 2;

/// The source rate the importer assumes (Hz). The files carry no timestamps and upstream calls
/// the rate "about 60 Hz"; its totals (samples over recorded minutes) give 58.8 Hz on average,
/// the figure used here. What it rests on is [`SOURCE_RATE_NOTE`].
pub const SOURCE_RATE_HZ: f64 = 58.8;

/// Where [`SOURCE_RATE_HZ`] comes from and how far to trust it, as the manifest records it.
pub const SOURCE_RATE_NOTE: &str = "upstream's average (its totals: samples over recorded \
minutes, 58.8 Hz); the minutes are rounded to whole minutes (598 in all), which bounds the average \
to about +/-0.05 Hz; the rate of any one file is not known (nominal 60 Hz, so up to 2 % off)";

/// Upstream's figure for the gyroscope defect: "amplified about ten times".
pub const AMPLIFICATION: f64 = 10.0;

/// What to do with samples that are none of SA, LG, SD (standing and others).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OtherActivityRule {
    /// Keep them in the sequence (time stays continuous) but label them excluded: never a
    /// training target, never scored.
    KeepUnscored,
    /// Cut the leading and trailing runs of such samples; interior runs stay, unscored.
    Trim,
}

/// Importer settings.
#[derive(Debug, Clone)]
pub struct ImportOptions {
    /// Source rate (Hz); [`SOURCE_RATE_HZ`] by default (the files carry no timestamps).
    pub rate_in: f64,
    /// Canonical output rate (Hz).
    pub rate_out: f64,
    /// Complementary-filter weight of the integrated gyroscope, per source sample.
    pub alpha: f64,
    /// Low-pass cutoff (Hz) of the accelerometer-only tilt used for defective gyroscopes.
    pub accel_only_cutoff_hz: f64,
    /// A thigh gyroscope whose 99th percentile of |raw| exceeds this (LSB) is amplified.
    pub amplified_p99_lsb: f64,
    pub gyro_defect: GyroDefectPolicy,
    pub other_activity: OtherActivityRule,
    /// Causal (default: what a suit computes) or zero-phase resampling, smoothing and
    /// differentiation.
    pub processing: Processing,
    /// Longest run of unreadable cells in a used sensor column that [`repair`] fills and keeps
    /// scored; a longer run is filled but excluded.
    pub max_repair_gap: usize,
}

impl Default for ImportOptions {
    fn default() -> Self {
        Self {
            rate_in: SOURCE_RATE_HZ,
            rate_out: 30.0,
            alpha: 0.98,
            accel_only_cutoff_hz: 3.0,
            amplified_p99_lsb: 12000.0,
            gyro_defect: GyroDefectPolicy::Rescale,
            other_activity: OtherActivityRule::KeepUnscored,
            processing: Processing::Causal,
            max_repair_gap: 3,
        }
    }
}

impl ImportOptions {
    fn settings(&self) -> BTreeMap<String, String> {
        [
            ("rate_in_hz", self.rate_in.to_string()),
            (
                "rate_in_source",
                if self.rate_in == SOURCE_RATE_HZ {
                    SOURCE_RATE_NOTE.to_string()
                } else {
                    "set by the importer's caller".to_string()
                },
            ),
            ("rate_out_hz", self.rate_out.to_string()),
            ("complementary_alpha", self.alpha.to_string()),
            (
                "accel_only_cutoff_hz",
                self.accel_only_cutoff_hz.to_string(),
            ),
            ("amplified_p99_lsb", self.amplified_p99_lsb.to_string()),
            ("gyro_defect", format!("{:?}", self.gyro_defect)),
            ("other_activity", format!("{:?}", self.other_activity)),
            (
                "sagittal_axis",
                "gyro y; tilt atan2(acc z, -acc x)".to_string(),
            ),
            ("processing", self.processing.name().to_string()),
            (
                "resampling",
                match self.processing {
                    Processing::ZeroPhase => format!(
                        "windowed-sinc, cutoff {} x output Nyquist",
                        signal::ANTI_ALIAS_FRACTION
                    ),
                    Processing::Causal => format!(
                        "causal Butterworth order {}, cutoff {} x output Nyquist, latest \
                         sample at each output instant; accel-only tilt: Butterworth order {}, \
                         backward-difference rate",
                        signal::CAUSAL_ANTI_ALIAS_ORDER,
                        signal::ANTI_ALIAS_FRACTION,
                        ACCEL_ONLY_ORDER
                    ),
                },
            ),
            ("max_repair_gap", self.max_repair_gap.to_string()),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect()
    }
}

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
    fn describe(self) -> &'static str {
        match self {
            CellDefect::NotInteger => "not an integer",
            CellDefect::OutOfRange => "outside int16",
            CellDefect::UnknownActivity => "not a HuGaDB activity code",
        }
    }
}

/// One cell that [`parse_text`] could not read. Its value in [`RawFile::rows`] is a placeholder
/// (0 in a sensor column, [`UNREADABLE_ACTIVITY`] in `act`) until [`repair`] decides.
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

    fn column(&self, c: usize) -> Vec<f64> {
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
/// placeholder value, and [`repair`] decides what to do with it.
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
fn sensor_of(c: usize) -> &'static str {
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
///   [`Label::Excluded`], never a target and never scored.
/// - **`act`**: a label cannot be interpolated; the sample's activity is
///   [`UNREADABLE_ACTIVITY`] and it is excluded (action `samples-excluded`).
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

/// The state of one thigh gyroscope.
#[derive(Debug, Clone, PartialEq)]
pub struct GyroCheck {
    /// 99th percentile of |raw| over the three axes (LSB).
    pub p99_abs_lsb: f64,
    /// Samples with some axis at the int16 limit.
    pub clipped_samples: usize,
    pub amplified: bool,
}

impl GyroCheck {
    pub fn defective(&self) -> bool {
        self.amplified || self.clipped_samples > 0
    }
}

/// Checks the thigh gyroscope whose sensor block starts at column `base`.
pub fn check_gyro(raw: &RawFile, base: usize, threshold_lsb: f64) -> GyroCheck {
    let mut mags: Vec<i32> = Vec::with_capacity(raw.rows.len() * 3);
    let mut clipped = 0;
    for r in &raw.rows {
        let g = &r[base + 3..base + 6];
        if g.iter()
            .any(|&v| v >= i16::MAX as i32 || v <= i16::MIN as i32)
        {
            clipped += 1;
        }
        mags.extend(g.iter().map(|v| v.abs()));
    }
    mags.sort_unstable();
    let p99 = mags[((mags.len() - 1) as f64 * 0.99).round() as usize] as f64;
    GyroCheck {
        p99_abs_lsb: p99,
        clipped_samples: clipped,
        amplified: p99 > threshold_lsb,
    }
}

/// Evidence for the sagittal axis of one thigh sensor: for gyro x, y and z, the standard
/// deviation (°/s) during stair samples, and the correlation between the integrated rate and the
/// accelerometer tilt in the x–z plane (both high-passed by a 2.5 s moving average and smoothed
/// by a 0.15 s one, at the source rate).
#[derive(Debug, Clone)]
pub struct AxisEvidence {
    pub stair_gyro_std: [f64; 3],
    pub tilt_correlation: [f64; 3],
}

/// Computes [`AxisEvidence`] for the sensor block at `base`; `None` without stair samples.
pub fn axis_evidence(raw: &RawFile, base: usize, rate: f64) -> Option<AxisEvidence> {
    let stairs: Vec<usize> = (0..raw.rows.len())
        .filter(|&i| matches!(raw.rows[i][ACTIVITY], 3 | 4))
        .collect();
    if stairs.len() < 10 {
        return None;
    }
    let tilt = signal::tilt_deg(&raw.column(base + 2), &raw.column(base));
    let band = |x: &[f64]| {
        let hp: Vec<f64> = x
            .iter()
            .zip(moving_average(x, (2.5 * rate) as usize))
            .map(|(a, m)| a - m)
            .collect();
        moving_average(&hp, (0.15 * rate) as usize)
    };
    let tilt_b = band(&tilt);
    let mut stair_gyro_std = [0.0; 3];
    let mut tilt_correlation = [0.0; 3];
    for k in 0..3 {
        let g: Vec<f64> = raw
            .column(base + 3 + k)
            .iter()
            .map(|v| v / GYRO_LSB_PER_DPS)
            .collect();
        let sel: Vec<f64> = stairs.iter().map(|&i| g[i]).collect();
        let mean = sel.iter().sum::<f64>() / sel.len() as f64;
        stair_gyro_std[k] =
            (sel.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / sel.len() as f64).sqrt();
        let mut integral = Vec::with_capacity(g.len());
        let mut acc = 0.0;
        for w in &g {
            acc += w / rate;
            integral.push(acc);
        }
        tilt_correlation[k] = signal::correlation(&tilt_b, &band(&integral));
    }
    Some(AxisEvidence {
        stair_gyro_std,
        tilt_correlation,
    })
}

/// Centred moving average over `win` samples (shrinking at the edges), by prefix sums.
fn moving_average(x: &[f64], win: usize) -> Vec<f64> {
    let n = x.len();
    let half = win.max(1) / 2;
    let mut prefix = vec![0.0; n + 1];
    for i in 0..n {
        prefix[i + 1] = prefix[i] + x[i];
    }
    (0..n)
        .map(|i| {
            let lo = i.saturating_sub(half);
            let hi = (i + half + 1).min(n);
            (prefix[hi] - prefix[lo]) / (hi - lo) as f64
        })
        .collect()
}

/// `HuGaDB_v1_various_01_04.txt` → user `p01`, sequence `p01-04`, condition `various`.
pub fn names_from_file(path: &Path) -> Result<(UserId, String, String), DataError> {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    let parts: Vec<&str> = stem.split('_').collect();
    let bad = || {
        DataError::invalid(
            path,
            "file name is not HuGaDB_v1_<activity>_<participant>_<counter>.txt",
        )
    };
    if parts.len() != 5 || parts[0] != "HuGaDB" || parts[1] != "v1" {
        return Err(bad());
    }
    let participant: u32 = parts[3].parse().map_err(|_| bad())?;
    let counter: u32 = parts[4].parse().map_err(|_| bad())?;
    let user =
        UserId::new(format!("p{participant:02}")).map_err(|m| DataError::invalid(path, m))?;
    let id = format!("p{participant:02}-{}-{counter:02}", parts[2]);
    Ok((user, id, parts[2].to_string()))
}

/// One converted file: the sequence (or `None` when the defect policy excluded it), its manifest
/// entry with findings and raw counts.
pub struct Converted {
    pub sequence: Option<Sequence>,
    pub entry: SequenceEntry,
}

/// The resampler, smoother and derivative of one processing chain.
struct Chain<'a>(&'a ImportOptions);

impl Chain<'_> {
    fn resample(&self, x: &[f64]) -> Result<Vec<f64>, DataError> {
        let o = self.0;
        match o.processing {
            Processing::ZeroPhase => Ok(signal::resample(x, o.rate_in, o.rate_out)),
            Processing::Causal => signal::resample_causal(x, o.rate_in, o.rate_out),
        }
    }

    /// The accelerometer-only tilt's smoother at the source rate.
    fn smooth(&self, x: &[f64]) -> Result<Vec<f64>, DataError> {
        let o = self.0;
        match o.processing {
            Processing::ZeroPhase => Ok(signal::lowpass(x, o.rate_in, o.accel_only_cutoff_hz)),
            Processing::Causal => {
                signal::lowpass_causal(x, o.rate_in, o.accel_only_cutoff_hz, ACCEL_ONLY_ORDER)
            }
        }
    }

    fn derivative(&self, x: &[f64]) -> Vec<f64> {
        match self.0.processing {
            Processing::ZeroPhase => signal::derivative(x, self.0.rate_out),
            Processing::Causal => signal::derivative_backward(x, self.0.rate_out),
        }
    }
}

/// Converts a parsed file into a canonical sequence: its bad cells [`repair`]ed, then the
/// gyroscope check and the chosen [`Processing`] chain.
pub fn convert(raw: &RawFile, opts: &ImportOptions) -> Result<Converted, DataError> {
    let (user, id, condition) = names_from_file(&raw.path)?;
    let repaired = repair(raw, opts);
    let raw = &repaired.raw;
    let chain = Chain(opts);
    let mut findings = repaired.findings;
    let mut legs = Vec::new(); // (angle, velocity) at the output rate, left then right
    let mut excluded = false;
    for (sensor, base) in [("left_thigh", LEFT_THIGH), ("right_thigh", RIGHT_THIGH)] {
        let check = check_gyro(raw, base, opts.amplified_p99_lsb);
        let tilt = signal::tilt_deg(&raw.column(base + 2), &raw.column(base));
        let (angle, velocity) = if check.defective() {
            let action = match opts.gyro_defect {
                GyroDefectPolicy::AccelOnly => "accel-only-angle",
                GyroDefectPolicy::Rescale => "gyro-rescaled",
                GyroDefectPolicy::Exclude => {
                    excluded = true;
                    "file-excluded"
                }
            };
            findings.push(Finding {
                sensor: sensor.to_string(),
                kind: if check.amplified {
                    "gyro-amplified"
                } else {
                    "gyro-clipped"
                }
                .to_string(),
                detail: format!(
                    "p99 |gyro| = {:.0} LSB ({:.0} deg/s), {} samples at the int16 limit",
                    check.p99_abs_lsb,
                    check.p99_abs_lsb / GYRO_LSB_PER_DPS,
                    check.clipped_samples
                ),
                action: action.to_string(),
                samples: None,
            });
            if opts.gyro_defect == GyroDefectPolicy::Rescale && check.amplified {
                let gyro: Vec<f64> = raw
                    .column(base + 4)
                    .iter()
                    .map(|v| v / GYRO_LSB_PER_DPS / AMPLIFICATION)
                    .collect();
                let fused = signal::complementary(&tilt, &gyro, opts.rate_in, opts.alpha);
                (chain.resample(&fused)?, chain.resample(&gyro)?)
            } else {
                let angle = chain.resample(&chain.smooth(&tilt)?)?;
                let velocity = chain.derivative(&angle);
                (angle, velocity)
            }
        } else {
            let gyro: Vec<f64> = raw
                .column(base + 4)
                .iter()
                .map(|v| v / GYRO_LSB_PER_DPS)
                .collect();
            let fused = signal::complementary(&tilt, &gyro, opts.rate_in, opts.alpha);
            (chain.resample(&fused)?, chain.resample(&gyro)?)
        };
        legs.push((angle, velocity));
    }
    let idx = signal::nearest_indices(raw.rows.len(), opts.rate_in, opts.rate_out);
    let activity: Vec<u16> = idx.iter().map(|&i| raw.rows[i][ACTIVITY] as u16).collect();
    // An output sample is excluded when the raw sample its label comes from is (a long sensor
    // gap, an unreadable label).
    let labels: Vec<Label> = activity
        .iter()
        .zip(&idx)
        .map(|(&a, &i)| match class_of(a) {
            Some(c) if !repaired.excluded[i] => Label::Class(c),
            _ => Label::Excluded,
        })
        .collect();
    let (lo, hi) = match opts.other_activity {
        OtherActivityRule::KeepUnscored => (0, labels.len()),
        OtherActivityRule::Trim => {
            let lo = labels
                .iter()
                .position(|l| *l != Label::Excluded)
                .unwrap_or(0);
            let hi = labels
                .iter()
                .rposition(|l| *l != Label::Excluded)
                .map_or(lo, |p| p + 1);
            (lo, hi)
        }
    };
    let to_f32 = |v: &[f64]| v[lo..hi].iter().map(|&x| x as f32).collect::<Vec<f32>>();
    let seq = Sequence {
        id: id.clone(),
        user,
        condition,
        rate_hz: opts.rate_out,
        feature_names: thigh_features().into_iter().map(|f| f.name).collect(),
        columns: vec![
            to_f32(&legs[0].0),
            to_f32(&legs[1].0),
            to_f32(&legs[0].1),
            to_f32(&legs[1].1),
        ],
        labels: labels[lo..hi].to_vec(),
        activity: activity[lo..hi].to_vec(),
    };
    let file_name = raw
        .path
        .file_name()
        .map(|n| n.to_string_lossy().to_string());
    let mut entry = SequenceEntry::describe(&seq, format!("sequences/{id}.parquet"));
    entry.source_file = file_name;
    entry.raw_label_counts = raw.label_counts();
    entry.findings = findings;
    Ok(Converted {
        sequence: (!excluded).then_some(seq),
        entry,
    })
}

/// The outcome of an import: the manifest written, and the errors of rejected files.
pub struct ImportReport {
    pub manifest: Manifest,
    pub errors: Vec<DataError>,
}

/// Imports every `HuGaDB_v1_*.txt` file of `src` into the dataset folder `out`, named `name`.
/// A file that fails is reported and skipped; every good file is written.
/// `progress` is called before each file with (index, total, path).
pub fn import_dir(
    src: &Path,
    out: &Path,
    name: &str,
    opts: &ImportOptions,
    progress: &mut dyn FnMut(usize, usize, &Path),
) -> Result<ImportReport, DataError> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(src)
        .map_err(|e| DataError::io(src, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .map(|n| n.to_string_lossy())
                .is_some_and(|n| n.starts_with("HuGaDB_v1_") && n.ends_with(".txt"))
        })
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(DataError::invalid(src, "no HuGaDB_v1_*.txt files here"));
    }
    let mut seqs = Vec::new();
    let mut entries = Vec::new();
    let mut rejected = Vec::new();
    let mut errors = Vec::new();
    for (i, path) in files.iter().enumerate() {
        progress(i, files.len(), path);
        match parse_file(path).and_then(|raw| convert(&raw, opts)) {
            Ok(Converted {
                sequence: Some(seq),
                entry,
            }) => {
                seqs.push(seq);
                entries.push(entry);
            }
            Ok(Converted {
                sequence: None,
                entry,
            }) => rejected.push(Rejected {
                file: entry.source_file.clone().unwrap_or_default(),
                error: format!(
                    "excluded by the gyroscope-defect policy: {}",
                    entry
                        .findings
                        .iter()
                        .map(|f| format!("{} {} ({})", f.sensor, f.kind, f.detail))
                        .collect::<Vec<_>>()
                        .join("; ")
                ),
            }),
            Err(e) => {
                rejected.push(Rejected {
                    file: path
                        .file_name()
                        .map(|n| n.to_string_lossy().to_string())
                        .unwrap_or_default(),
                    error: e.to_string(),
                });
                errors.push(e);
            }
        }
    }
    let mut activity_codes: BTreeMap<u16, String> = ACTIVITIES
        .iter()
        .map(|(k, v)| (*k, v.to_string()))
        .collect();
    // The placeholder code is named only where it occurs, so a clean import's manifest is the
    // one it always was.
    if entries
        .iter()
        .any(|e| e.raw_label_counts.contains_key(&UNREADABLE_ACTIVITY))
    {
        activity_codes.insert(UNREADABLE_ACTIVITY, "unreadable".to_string());
    }
    let manifest = Manifest {
        format: MANIFEST_FORMAT,
        name: name.to_string(),
        description: "HuGaDB v1 stair and level-walking recordings, thigh sagittal angles and rates".into(),
        source: Source {
            kind: "hugadb-v1".into(),
            path: Some(src.display().to_string()),
            citation: Some(
                "R. Chereshnev, A. Kertész-Farkas, HuGaDB: Human Gait Database for Activity Recognition from Wearable Inertial Sensor Networks, AIST 2017, doi:10.1007/978-3-319-73013-4_12".into(),
            ),
            settings: opts.settings(),
            synthetic: false,
        },
        rate_hz: opts.rate_out,
        features: thigh_features(),
        classes: Class::ALL.iter().map(|c| c.name().to_string()).collect(),
        label_rule: match opts.other_activity {
            OtherActivityRule::KeepUnscored => "walking=LG, going_up=SA, going_down=SD; every other activity kept in the sequence, labelled excluded (never a target, never scored)".into(),
            OtherActivityRule::Trim => "walking=LG, going_up=SA, going_down=SD; leading and trailing other activities cut; interior ones kept, labelled excluded".into(),
        },
        activity_codes,
        sequences: entries,
        rejected,
        fingerprint: String::new(),
    };
    let manifest = crate::store::write_dataset(out, manifest, &seqs)?;
    Ok(ImportReport { manifest, errors })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> String {
        let names: Vec<String> = (0..COLUMNS)
            .map(|c| {
                if c < 36 {
                    column_name(c)
                } else if c == 38 {
                    "act".into()
                } else {
                    format!("EMG_{c}")
                }
            })
            .collect();
        let mut names = names;
        names[0] = "acc_rf_x".into();
        format!(
            "#Activity\twalking\n#ActivityID\t1\n#Date 10-20-15-16\n{}\n",
            names.join("\t")
        )
    }

    fn row(act: i32) -> String {
        let mut cells = vec!["0".to_string(); COLUMNS];
        cells[12] = "-16384".into();
        cells[30] = "-16384".into();
        cells[ACTIVITY] = act.to_string();
        cells.join("\t")
    }

    #[test]
    fn parses_a_well_formed_file() {
        let text = format!("{}{}\n{}\n", header(), row(1), row(8));
        let raw = parse_text(Path::new("x.txt"), &text).expect("valid file");
        assert_eq!(raw.rows.len(), 2);
        assert_eq!(raw.label_counts().get(&8), Some(&1));
    }

    fn parse_error(text: &str) -> (usize, String) {
        match parse_text(Path::new("bad.txt"), text) {
            Err(DataError::Parse {
                line,
                message,
                path,
            }) => {
                assert_eq!(path, Path::new("bad.txt"));
                (line, message)
            }
            Err(e) => panic!("unexpected error kind {e}"),
            Ok(_) => panic!("bad input accepted"),
        }
    }

    fn row_with(act: i32, cells: &[(usize, &str)]) -> String {
        let mut r: Vec<String> = row(act).split('\t').map(str::to_string).collect();
        for &(c, t) in cells {
            r[c] = t.to_string();
        }
        r.join("\t")
    }

    fn parse_ok(text: &str) -> RawFile {
        match parse_text(Path::new("HuGaDB_v1_various_01_00.txt"), text) {
            Ok(r) => r,
            Err(e) => panic!("rejected: {e}"),
        }
    }

    #[test]
    fn truncated_interior_row_names_the_line() {
        // A short row followed by more rows: nothing says which cells are missing.
        let short: String = row(1).chars().take(30).collect();
        let text = format!("{}{}\n{short}\n{}\n", header(), row(1), row(1));
        let (line, msg) = parse_error(&text);
        assert_eq!(line, 6);
        assert!(msg.contains("columns, expected 39"), "{msg}");
    }

    #[test]
    fn short_last_row_with_a_newline_is_still_an_error() {
        let short: String = row(1).chars().take(30).collect();
        let text = format!("{}{}\n{short}\n", header(), row(1));
        let (line, msg) = parse_error(&text);
        assert_eq!(line, 6);
        assert!(msg.contains("columns, expected 39"), "{msg}");
    }

    #[test]
    fn last_row_cut_mid_write_is_dropped() {
        let mut text = format!("{}{}\n{}\n{}\n", header(), row(1), row(3), row(1));
        text.truncate(text.len() - 20);
        let raw = parse_ok(&text);
        assert_eq!(raw.rows.len(), 2);
        assert_eq!(raw.rows[1][ACTIVITY], 3);
        let d = raw
            .dropped_last_line
            .as_ref()
            .expect("dropped line reported");
        assert_eq!(d.line, 7);
        assert!(d.cells < COLUMNS, "{d:?}");
        let f = repair(&raw, &ImportOptions::default()).findings;
        assert_eq!(f.len(), 1, "{f:?}");
        assert_eq!(
            (f[0].kind.as_str(), f[0].action.as_str()),
            ("truncated-last-line", "line-dropped")
        );
        assert!(f[0].detail.contains("line 7"), "{}", f[0].detail);
        // A file whose only data row is cut has no samples left: rejected.
        let mut only = format!("{}{}\n", header(), row(1));
        only.truncate(only.len() - 20);
        let (_, msg) = parse_error(&only);
        assert!(msg.contains("no samples"), "{msg}");
    }

    #[test]
    fn wrong_column_count_names_the_line() {
        let text = format!("{}{}\n{}\t5\n", header(), row(1), row(1));
        let (line, msg) = parse_error(&text);
        assert_eq!(line, 6);
        assert!(msg.contains("40 columns"), "{msg}");
        // Too many cells on an unterminated last line is not a cut: still an error.
        let text = format!("{}{}\n{}\t5", header(), row(1), row(1));
        let (line, _) = parse_error(&text);
        assert_eq!(line, 6);
    }

    #[test]
    fn non_integer_cell_is_listed_not_fatal() {
        let text = format!(
            "{}{}\n{}\n",
            header(),
            row(1),
            row_with(1, &[(RIGHT_THIGH, "12.5")])
        );
        let raw = parse_ok(&text);
        assert_eq!(raw.rows.len(), 2);
        assert_eq!(
            raw.bad_cells,
            vec![BadCell {
                row: 1,
                line: 6,
                column: RIGHT_THIGH,
                text: "12.5".into(),
                defect: CellDefect::NotInteger,
            }]
        );
        assert_eq!(raw.rows[1][RIGHT_THIGH], 0, "placeholder");
        assert_eq!(raw.lines, vec![5, 6]);
    }

    #[test]
    fn out_of_range_sensor_cell_is_listed_and_emg_is_not_range_checked() {
        // Shin acc x of the right leg (column 6) past int16; EMG is uint8 upstream and unused,
        // its values are not checked.
        let text = format!(
            "{}{}\n",
            header(),
            row_with(1, &[(6, "40000"), (36, "40000")])
        );
        let raw = parse_ok(&text);
        assert_eq!(raw.bad_cells.len(), 1, "{:?}", raw.bad_cells);
        assert_eq!(raw.bad_cells[0].column, 6);
        assert_eq!(raw.bad_cells[0].defect, CellDefect::OutOfRange);
        assert_eq!(raw.rows[0][36], 40000);
        // The int16 limits themselves are valid readings (a clipped gyroscope).
        let text = format!(
            "{}{}\n",
            header(),
            row_with(1, &[(15, "32767"), (16, "-32768")])
        );
        assert!(parse_ok(&text).bad_cells.is_empty());
    }

    #[test]
    fn unknown_or_unreadable_label_becomes_the_unreadable_code() {
        let text = format!(
            "{}{}\n{}\n{}\n",
            header(),
            row(1),
            row(42),
            row_with(1, &[(ACTIVITY, "x")])
        );
        let raw = parse_ok(&text);
        let defects: Vec<(usize, CellDefect)> =
            raw.bad_cells.iter().map(|b| (b.line, b.defect)).collect();
        assert_eq!(
            defects,
            vec![
                (6, CellDefect::UnknownActivity),
                (7, CellDefect::NotInteger)
            ]
        );
        assert_eq!(raw.rows[1][ACTIVITY], UNREADABLE_ACTIVITY as i32);
        assert_eq!(raw.label_counts().get(&UNREADABLE_ACTIVITY), Some(&2));
    }

    #[test]
    fn used_columns_are_the_thigh_tilt_and_gyro_axes_and_the_label() {
        let used: Vec<String> = (0..COLUMNS)
            .filter(|&c| column_used(c))
            .map(column_name)
            .collect();
        assert_eq!(
            used,
            [
                "acc_rt_x",
                "acc_rt_z",
                "gyro_rt_x",
                "gyro_rt_y",
                "gyro_rt_z",
                "acc_lt_x",
                "acc_lt_z",
                "gyro_lt_x",
                "gyro_lt_y",
                "gyro_lt_z",
                "act"
            ]
        );
    }

    /// A file of `n` rows whose right-thigh gyro y ramps 10, 20, 30, …, with `bad` rows of that
    /// column unreadable.
    fn ramp_file(n: usize, bad: &[usize]) -> RawFile {
        let g = RIGHT_THIGH + 4;
        let mut text = header();
        for i in 0..n {
            let v = if bad.contains(&i) {
                "garbage".to_string()
            } else {
                (10 * (i + 1)).to_string()
            };
            text.push_str(&row_with(1, &[(g, &v)]));
            text.push('\n');
        }
        parse_ok(&text)
    }

    #[test]
    fn short_gap_is_interpolated_zero_phase_and_held_causally() {
        let g = RIGHT_THIGH + 4;
        let raw = ramp_file(10, &[3, 4, 5]);
        let zp = repair(
            &raw,
            &ImportOptions {
                processing: Processing::ZeroPhase,
                ..ImportOptions::default()
            },
        );
        let vals: Vec<i32> = zp.raw.rows.iter().map(|r| r[g]).collect();
        assert_eq!(vals, [10, 20, 30, 40, 50, 60, 70, 80, 90, 100]);
        assert!(zp.excluded.iter().all(|e| !e));
        assert_eq!(zp.findings.len(), 1);
        let f = &zp.findings[0];
        assert_eq!(
            (f.sensor.as_str(), f.kind.as_str(), f.action.as_str()),
            ("right_thigh", "bad-cell", "interpolated")
        );
        assert_eq!(f.samples, Some(3));
        assert!(
            f.detail.contains("lines 8-10") && f.detail.contains("gyro_rt_y"),
            "{}",
            f.detail
        );
        let causal = repair(
            &raw,
            &ImportOptions {
                processing: Processing::Causal,
                ..ImportOptions::default()
            },
        );
        let vals: Vec<i32> = causal.raw.rows.iter().map(|r| r[g]).collect();
        assert_eq!(vals, [10, 20, 30, 30, 30, 30, 70, 80, 90, 100]);
        assert_eq!(causal.findings[0].action, "held-last-value");
        assert!(causal.excluded.iter().all(|e| !e));
    }

    #[test]
    fn long_gap_is_filled_and_excluded() {
        let raw = ramp_file(12, &[2, 3, 4, 5]);
        let zero_phase = ImportOptions {
            processing: Processing::ZeroPhase,
            ..ImportOptions::default()
        };
        let r = repair(&raw, &zero_phase);
        let excluded: Vec<usize> = (0..12).filter(|&i| r.excluded[i]).collect();
        assert_eq!(excluded, [2, 3, 4, 5]);
        assert_eq!(r.findings[0].action, "samples-excluded");
        assert_eq!(r.findings[0].samples, Some(4));
        // Filled all the same, so the filters see no step.
        assert_eq!(r.raw.rows[4][RIGHT_THIGH + 4], 50);
        // A longer allowance keeps them.
        let lenient = repair(
            &raw,
            &ImportOptions {
                max_repair_gap: 4,
                ..zero_phase
            },
        );
        assert!(lenient.excluded.iter().all(|e| !e));
    }

    #[test]
    fn gap_at_the_start_holds_the_first_valid_value_and_is_excluded_causally() {
        let g = RIGHT_THIGH + 4;
        let raw = ramp_file(6, &[0]);
        let zp = repair(
            &raw,
            &ImportOptions {
                processing: Processing::ZeroPhase,
                ..ImportOptions::default()
            },
        );
        assert_eq!(zp.raw.rows[0][g], 20);
        assert!(!zp.excluded[0]);
        let causal = repair(
            &raw,
            &ImportOptions {
                processing: Processing::Causal,
                ..ImportOptions::default()
            },
        );
        assert!(causal.excluded[0] && !causal.excluded[1]);
        assert_eq!(causal.findings[0].action, "samples-excluded");
    }

    #[test]
    fn bad_label_excludes_its_sample_and_unused_column_is_ignored() {
        let text = format!(
            "{}{}\n{}\n{}\n{}\n",
            header(),
            row(1),
            row_with(1, &[(ACTIVITY, "?")]),
            row_with(1, &[(24, "99999")]),
            row(1)
        );
        let raw = parse_ok(&text);
        let r = repair(&raw, &ImportOptions::default());
        assert_eq!(r.excluded, [false, true, false, false]);
        let got: Vec<(&str, &str)> = r
            .findings
            .iter()
            .map(|f| (f.sensor.as_str(), f.action.as_str()))
            .collect();
        // Sorted by column: left shin acc x (24) before act (38).
        assert_eq!(
            got,
            [
                ("left_shin", "ignored-unused-column"),
                ("labels", "samples-excluded")
            ]
        );
        assert!(
            r.findings[0].detail.contains("line 7")
                && r.findings[0].detail.contains("acc_ls_x")
                && r.findings[0].detail.contains("99999"),
            "{}",
            r.findings[0].detail
        );
        // The unused cell keeps its placeholder: nothing reads it.
        assert_eq!(r.raw.rows[2][24], 0);
    }

    #[test]
    fn bad_label_sample_is_excluded_in_the_sequence() {
        // Eight rows of walking, the label of row 4 unreadable: at 30 Hz, output 2 takes row 4.
        let mut text = header();
        for i in 0..8 {
            let r = if i == 4 {
                row_with(1, &[(ACTIVITY, "1x")])
            } else {
                row(1)
            };
            text.push_str(&r);
            text.push('\n');
        }
        let raw = parse_ok(&text);
        let c = convert(&raw, &ImportOptions::default()).expect("converts");
        let seq = c.sequence.expect("kept");
        assert_eq!(
            seq.labels,
            [
                Label::Class(Class::LG),
                Label::Class(Class::LG),
                Label::Excluded,
                Label::Class(Class::LG)
            ]
        );
        assert_eq!(seq.activity[2], UNREADABLE_ACTIVITY);
        assert_eq!(c.entry.raw_label_counts.get(&UNREADABLE_ACTIVITY), Some(&1));
    }

    #[test]
    fn missing_header_and_empty_body_are_errors() {
        let (line, msg) = parse_error(&row(1));
        assert_eq!(line, 1);
        assert!(msg.contains("#Activity"), "{msg}");
        let (_, msg) = parse_error(&header());
        assert!(msg.contains("no samples"), "{msg}");
    }

    #[test]
    fn file_names_give_user_and_sequence() {
        let (u, id, cond) =
            names_from_file(Path::new("/x/HuGaDB_v1_various_03_18.txt")).expect("valid name");
        assert_eq!(
            (u.as_str(), id.as_str(), cond.as_str()),
            ("p03", "p03-various-18", "various")
        );
        assert!(names_from_file(Path::new("notes.txt")).is_err());
    }
}
