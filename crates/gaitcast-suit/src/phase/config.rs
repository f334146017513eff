//! The estimator's settings and their check.

use serde::{Deserialize, Serialize};

use crate::error::{Result, SuitError};

/// Settings of the gait-phase estimator. Times are in seconds, angles in degrees.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct PhaseConfig {
    /// Swing as a fraction of the gait cycle (paper: about 0.4).
    pub swing_fraction: f64,
    /// The stride period assumed before two heel strikes have been seen.
    pub default_stride_s: f64,
    /// T1 → T1 intervals outside `[min_stride_s, max_stride_s]` are not strides (a pause, a
    /// missed event) and do not enter the stride estimate.
    pub min_stride_s: f64,
    pub max_stride_s: f64,
    /// The stride estimate is the median of this many most recent strides.
    pub stride_history: usize,
    /// Half-width of the velocity's Schmitt trigger (deg/s).
    pub velocity_hysteresis_dps: f64,
    /// Smallest angle change between a T2 and a T1 (either order) that counts as a swing.
    pub min_swing_deg: f64,
    /// Shortest interval between two accepted events.
    pub refractory_s: f64,
    /// Time constant of the running midline of the angle.
    pub midline_tau_s: f64,
    /// Without an event for this long, the phase is unknown.
    pub stale_s: f64,
    /// Samples spanned by the backward difference that derives a missing velocity.
    pub derive_span: usize,
}

impl Default for PhaseConfig {
    fn default() -> Self {
        Self {
            swing_fraction: 0.4,
            default_stride_s: 1.1,
            min_stride_s: 0.5,
            max_stride_s: 2.5,
            stride_history: 5,
            velocity_hysteresis_dps: 10.0,
            min_swing_deg: 10.0,
            refractory_s: 0.15,
            midline_tau_s: 2.0,
            stale_s: 2.5,
            derive_span: 2,
        }
    }
}

impl PhaseConfig {
    /// Checks that every value is finite and in range, and that the values fit together.
    pub fn check(&self) -> Result<()> {
        let bad = |m: String| Err(SuitError::Config(format!("phase: {m}")));
        let finite = [
            ("swing-fraction", self.swing_fraction),
            ("default-stride-s", self.default_stride_s),
            ("min-stride-s", self.min_stride_s),
            ("max-stride-s", self.max_stride_s),
            ("velocity-hysteresis-dps", self.velocity_hysteresis_dps),
            ("min-swing-deg", self.min_swing_deg),
            ("refractory-s", self.refractory_s),
            ("midline-tau-s", self.midline_tau_s),
            ("stale-s", self.stale_s),
        ];
        if let Some((name, v)) = finite.iter().find(|(_, v)| !v.is_finite()) {
            return bad(format!("{name} must be a finite number, got {v}"));
        }
        if !(self.swing_fraction > 0.0 && self.swing_fraction < 1.0) {
            return bad(format!(
                "swing-fraction must be in (0, 1), got {}",
                self.swing_fraction
            ));
        }
        if !(self.min_stride_s > 0.0
            && self.min_stride_s <= self.default_stride_s
            && self.default_stride_s <= self.max_stride_s)
        {
            return bad(format!(
                "needs 0 < min-stride-s <= default-stride-s <= max-stride-s, got {} / {} / {}",
                self.min_stride_s, self.default_stride_s, self.max_stride_s
            ));
        }
        if self.stride_history == 0 {
            return bad("stride-history must be at least 1".into());
        }
        if self.velocity_hysteresis_dps < 0.0 || self.min_swing_deg < 0.0 {
            return bad(format!(
                "velocity-hysteresis-dps and min-swing-deg must not be negative, got {} and {}",
                self.velocity_hysteresis_dps, self.min_swing_deg
            ));
        }
        if !(self.refractory_s >= 0.0 && self.refractory_s < self.min_stride_s) {
            return bad(format!(
                "refractory-s must be in [0, min-stride-s), got {}",
                self.refractory_s
            ));
        }
        if self.midline_tau_s <= 0.0 || self.stale_s <= 0.0 {
            return bad(format!(
                "midline-tau-s and stale-s must be positive, got {} and {}",
                self.midline_tau_s, self.stale_s
            ));
        }
        if !(1..=16).contains(&self.derive_span) {
            return bad(format!(
                "derive-span must be in 1..=16 samples, got {}",
                self.derive_span
            ));
        }
        Ok(())
    }
}
