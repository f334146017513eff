//! The thigh gyroscopes: the amplification and clipping check per file and sensor, and the
//! evidence for the sagittal axis.

use super::{ACTIVITY, GYRO_LSB_PER_DPS, RawFile};
use crate::signal;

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
