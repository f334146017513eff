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

mod chain;
mod convert;
mod gyro;
mod import;
mod options;
mod parse;
mod repair;

pub use crate::signal::Processing;
pub use convert::{Converted, convert, names_from_file};
pub use gyro::{AxisEvidence, GyroCheck, axis_evidence, check_gyro};
pub use import::{ImportReport, import_dir};
pub use options::{
    ACCEL_ONLY_ORDER, AMPLIFICATION, GyroDefectPolicy, ImportOptions, OtherActivityRule,
    SOURCE_RATE_HZ, SOURCE_RATE_NOTE,
};
pub use parse::{
    BadCell, CellDefect, DroppedLine, RawFile, UNREADABLE_ACTIVITY, column_name, column_used,
    parse_file, parse_text,
};
pub use repair::{Repaired, repair};

use crate::schema::Class;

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

#[cfg(test)]
mod tests;
