//! Importer for the raw HuGaDB v1 recordings (Chereshnev & Kertész-Farkas, AIST 2017).
//!
//! Reads the `HuGaDB_v1_*.txt` files exactly as upstream distributes them: four header lines
//! (`#Activity`, `#ActivityID`, `#Date`, column names), then one tab-separated row of 39 integers
//! per sample at a nominal 60 Hz. Per sequence it produces the canonical thigh features at 30 Hz:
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
//!   the action. Measured with the Random Forest, leave-one-user-out over the 15 users: mean
//!   AUROC 0.881 with `rescale`, 0.771 with `accel-only` (the accelerometer-only angle of half
//!   the users is a much poorer signal).
//! - **Resampling.** 60 → 30 Hz with the anti-aliased resampler of [`crate::signal`]; labels take
//!   the nearest source sample.
//! - **Labels.** 1 walking → LG, 3 going up → SA, 4 going down → SD; every other activity
//!   (standing, …) follows [`OtherActivityRule`].
//!
//! Errors: a file that cannot be parsed (truncated, wrong column count, a non-integer cell, an
//! unknown activity code, a missing header) is rejected whole with an error naming the file and
//! the line; the other files are still imported (report and go on), and the manifest lists the
//! rejected files.

use crate::error::DataError;
use crate::manifest::{Finding, MANIFEST_FORMAT, Manifest, Rejected, SequenceEntry, Source};
use crate::schema::{Class, Label, Sequence, UserId, thigh_features};
use crate::signal;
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
    /// Nominal source rate (Hz).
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
}

impl Default for ImportOptions {
    fn default() -> Self {
        Self {
            rate_in: 60.0,
            rate_out: 30.0,
            alpha: 0.98,
            accel_only_cutoff_hz: 3.0,
            amplified_p99_lsb: 12000.0,
            gyro_defect: GyroDefectPolicy::Rescale,
            other_activity: OtherActivityRule::KeepUnscored,
        }
    }
}

impl ImportOptions {
    fn settings(&self) -> BTreeMap<String, String> {
        [
            ("rate_in_hz", self.rate_in.to_string()),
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
            (
                "resampling",
                format!(
                    "windowed-sinc, cutoff {} x output Nyquist",
                    signal::ANTI_ALIAS_FRACTION
                ),
            ),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect()
    }
}

/// One raw file, parsed: the rows as they are, and the activity codes.
#[derive(Debug, Clone)]
pub struct RawFile {
    pub path: PathBuf,
    /// `rows[i][c]`: sample i, column c (0..39).
    pub rows: Vec<[i32; COLUMNS]>,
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

/// Parses one raw file. Any defect rejects the file with its path and line number.
pub fn parse_file(path: &Path) -> Result<RawFile, DataError> {
    let text = std::fs::read_to_string(path).map_err(|e| DataError::io(path, e))?;
    parse_text(path, &text)
}

/// Parses the text of a raw file (`path` is used in errors only).
pub fn parse_text(path: &Path, text: &str) -> Result<RawFile, DataError> {
    let err = |line: usize, message: String| DataError::Parse {
        path: path.to_path_buf(),
        line,
        message,
    };
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim_end_matches('\r')));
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
    let mut rows = Vec::new();
    for (n, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let mut row = [0i32; COLUMNS];
        let mut count = 0;
        for (c, cell) in line
            .split('\t')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .enumerate()
        {
            if c < COLUMNS {
                row[c] = cell.parse::<i32>().map_err(|_| {
                    err(
                        n,
                        format!(
                            "column {} ({}): {:?} is not an integer",
                            c + 1,
                            column_name(c),
                            truncate(cell)
                        ),
                    )
                })?;
            }
            count = c + 1;
        }
        if count != COLUMNS {
            return Err(err(
                n,
                format!("{count} columns, expected {COLUMNS} (truncated or malformed row)"),
            ));
        }
        for (c, v) in row.iter().enumerate().take(36) {
            if !(i16::MIN as i32..=i16::MAX as i32).contains(v) {
                return Err(err(
                    n,
                    format!(
                        "column {} ({}): {v} is outside int16",
                        c + 1,
                        column_name(c)
                    ),
                ));
            }
        }
        let code = row[ACTIVITY];
        if !ACTIVITIES.iter().any(|(k, _)| *k as i32 == code) {
            return Err(err(n, format!("unknown activity code {code}")));
        }
        rows.push(row);
    }
    if rows.is_empty() {
        return Err(err(5, "no samples after the header".into()));
    }
    Ok(RawFile {
        path: path.to_path_buf(),
        rows,
    })
}

fn truncate(s: &str) -> String {
    s.chars().take(40).collect()
}

fn column_name(c: usize) -> String {
    const SENSORS: [&str; 6] = ["rf", "rs", "rt", "lf", "ls", "lt"];
    const AXES: [&str; 6] = ["acc_x", "acc_y", "acc_z", "gyro_x", "gyro_y", "gyro_z"];
    match c {
        0..=35 => format!("{}_{}", SENSORS[c / 6], AXES[c % 6]),
        36 => "EMG_r".into(),
        37 => "EMG_l".into(),
        _ => "act".into(),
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

/// Converts a parsed file into a canonical sequence.
pub fn convert(raw: &RawFile, opts: &ImportOptions) -> Result<Converted, DataError> {
    let (user, id, condition) = names_from_file(&raw.path)?;
    let mut findings = Vec::new();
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
            });
            if opts.gyro_defect == GyroDefectPolicy::Rescale && check.amplified {
                let gyro: Vec<f64> = raw
                    .column(base + 4)
                    .iter()
                    .map(|v| v / GYRO_LSB_PER_DPS / AMPLIFICATION)
                    .collect();
                let fused = signal::complementary(&tilt, &gyro, opts.rate_in, opts.alpha);
                (
                    signal::resample(&fused, opts.rate_in, opts.rate_out),
                    signal::resample(&gyro, opts.rate_in, opts.rate_out),
                )
            } else {
                let smooth = signal::lowpass(&tilt, opts.rate_in, opts.accel_only_cutoff_hz);
                let angle = signal::resample(&smooth, opts.rate_in, opts.rate_out);
                let velocity = signal::derivative(&angle, opts.rate_out);
                (angle, velocity)
            }
        } else {
            let gyro: Vec<f64> = raw
                .column(base + 4)
                .iter()
                .map(|v| v / GYRO_LSB_PER_DPS)
                .collect();
            let fused = signal::complementary(&tilt, &gyro, opts.rate_in, opts.alpha);
            (
                signal::resample(&fused, opts.rate_in, opts.rate_out),
                signal::resample(&gyro, opts.rate_in, opts.rate_out),
            )
        };
        legs.push((angle, velocity));
    }
    let idx = signal::nearest_indices(raw.rows.len(), opts.rate_in, opts.rate_out);
    let activity: Vec<u16> = idx.iter().map(|&i| raw.rows[i][ACTIVITY] as u16).collect();
    let labels: Vec<Label> = activity
        .iter()
        .map(|&a| class_of(a).map_or(Label::Excluded, Label::Class))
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
        activity_codes: ACTIVITIES.iter().map(|(k, v)| (*k, v.to_string())).collect(),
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

    #[test]
    fn truncated_row_names_the_line() {
        let mut text = format!("{}{}\n{}\n", header(), row(1), row(1));
        text.truncate(text.len() - 20);
        let (line, msg) = parse_error(&text);
        assert_eq!(line, 6);
        assert!(msg.contains("columns, expected 39"), "{msg}");
    }

    #[test]
    fn wrong_column_count_names_the_line() {
        let text = format!("{}{}\n{}\t5\n", header(), row(1), row(1));
        let (line, msg) = parse_error(&text);
        assert_eq!(line, 6);
        assert!(msg.contains("40 columns"), "{msg}");
    }

    #[test]
    fn non_integer_cell_names_line_and_column() {
        let bad = row(1).replacen("-16384", "12.5", 1);
        let text = format!("{}{}\n{bad}\n", header(), row(1));
        let (line, msg) = parse_error(&text);
        assert_eq!(line, 6);
        assert!(
            msg.contains("rt_acc_x") && msg.contains("not an integer"),
            "{msg}"
        );
    }

    #[test]
    fn unknown_label_names_the_line() {
        let text = format!("{}{}\n{}\n", header(), row(1), row(42));
        let (line, msg) = parse_error(&text);
        assert_eq!(line, 6);
        assert!(msg.contains("unknown activity code 42"), "{msg}");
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
