//! The importer's settings: the source rate it assumes, what to do with a defective gyroscope
//! and with samples of other activities, the processing chain, and how the manifest records
//! them.

use super::Processing;
use crate::signal;
use std::collections::BTreeMap;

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
    /// Longest run of unreadable cells in a used sensor column that [`repair`](super::repair) fills and keeps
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
    pub(super) fn settings(&self) -> BTreeMap<String, String> {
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
