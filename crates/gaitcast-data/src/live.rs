//! The causal import, one raw sample at a time: what a suit computes from its thigh IMUs.
//!
//! [`ThighChain`] is the per-thigh chain of the HuGaDB importer's causal processing
//! ([`crate::signal::Processing::Causal`]) for a working gyroscope: the accelerometer tilt
//! `atan2(acc z, −acc x)`, the gyroscope's y axis scaled to °/s, the complementary filter at the
//! source rate, then the causal resampler ([`CausalResampler`]) for the angle and for the rate.
//! Fed the raw rows of a file, it gives the imported sequence's angle and velocity columns
//! sample for sample (test `the_live_chain_is_the_causal_import_sample_for_sample` in
//! `tests/live_chain.rs`, on real HuGaDB files).
//!
//! What it leaves out, on purpose: the importer's per-file gyroscope check (a 99th percentile
//! over the whole file, which no stream has) and its accelerometer-only fallback. A suit's
//! gyroscope scale is configured ([`ThighChain::new`]'s `dps_per_lsb`), including the rescale of
//! an amplified sensor (`1 / (16.4 × 10)`).

use crate::error::DataError;
use crate::signal::CausalResampler;

/// The causal chain of one thigh: raw accelerometer x, z and gyroscope y in, angle (°) and
/// angular rate (°/s) at the output rate out.
#[derive(Debug, Clone)]
pub struct ThighChain {
    alpha: f64,
    dt: f64,
    dps_per_lsb: f64,
    /// The complementary filter's angle after the latest input; `None` before the first.
    angle: Option<f64>,
    angle_out: CausalResampler,
    rate_out: CausalResampler,
}

impl ThighChain {
    /// From `rate_in` Hz raw samples to `rate_out` Hz outputs; `alpha` is the complementary
    /// filter's gyroscope weight per source sample; `dps_per_lsb` scales the raw gyroscope.
    pub fn new(
        rate_in: f64,
        rate_out: f64,
        alpha: f64,
        dps_per_lsb: f64,
    ) -> Result<Self, DataError> {
        if !(0.0..=1.0).contains(&alpha) || !dps_per_lsb.is_finite() || dps_per_lsb <= 0.0 {
            return Err(DataError::invalid(
                "live thigh chain",
                format!(
                    "alpha {alpha} must lie in [0, 1] and the gyroscope scale {dps_per_lsb} \
                     must be positive"
                ),
            ));
        }
        Ok(Self {
            alpha,
            dt: 1.0 / rate_in,
            dps_per_lsb,
            angle: None,
            angle_out: CausalResampler::new(rate_in, rate_out)?,
            rate_out: CausalResampler::new(rate_in, rate_out)?,
        })
    }

    /// Feeds one raw sample; `(angle °, rate °/s)` when an output instant was reached.
    pub fn push(&mut self, acc_x: f64, acc_z: f64, gyro_y: f64) -> Option<(f64, f64)> {
        let tilt = acc_z.atan2(-acc_x).to_degrees();
        let w = gyro_y * self.dps_per_lsb;
        let angle = match self.angle {
            None => tilt,
            Some(a) => self.alpha * (a + w * self.dt) + (1.0 - self.alpha) * tilt,
        };
        self.angle = Some(angle);
        let a = self.angle_out.push(angle);
        let r = self.rate_out.push(w);
        a.zip(r)
    }
}
