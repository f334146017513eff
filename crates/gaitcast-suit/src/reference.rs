//! The reference generator: the motor reference position of one leg, sample by sample.
//!
//! The paper's exosuit assists hip flexion during swing through a tendon; during stance the
//! cable is slightly released so that the leg can extend, and during swing it is pulled with an
//! amplitude modulated by the class of the current step, "applying different assistance gains
//! to match the physiological change in kinematics" (more hip flexion on stair ascent, less on
//! descent). Here, with `A` the base amplitude (in the motor's position units):
//!
//! - **stance** (T1 → T2): the constant release `stance_release · A` (a small negative value);
//! - **swing** (T2 → T3): a half-sine bump `g(class) · A · sin(π (k − T2) / (T3 − T2))`, which
//!   starts and ends at zero, with the gain `g` of the step class estimated at T2 (level-ground
//!   gain when no class is known);
//! - after T3 until the next T1, and whenever the phase is unknown: zero.
//!
//! The PID loop that tracks this reference is the motor's business, not this crate's.

use gaitcast_data::Class;
use serde::{Deserialize, Serialize};

use crate::error::{Result, SuitError};
use crate::phase::{GaitPhase, LegPhase};

/// Assistance gains per walking mode, multiplying the base amplitude during swing.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct ClassGains {
    pub sa: f64,
    pub lg: f64,
    pub sd: f64,
}

impl Default for ClassGains {
    fn default() -> Self {
        Self {
            sa: 1.3,
            lg: 1.0,
            sd: 0.7,
        }
    }
}

impl ClassGains {
    /// The gain of `class`.
    pub fn of(&self, class: Class) -> f64 {
        match class {
            Class::SA => self.sa,
            Class::LG => self.lg,
            Class::SD => self.sd,
        }
    }
}

/// Settings of the reference generator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct ReferenceConfig {
    /// The swing amplitude at gain 1, in motor position units.
    pub base_amplitude: f64,
    /// The stance level as a fraction of the base amplitude, in `[−0.5, 0]` (a release).
    pub stance_release: f64,
    pub gains: ClassGains,
}

impl Default for ReferenceConfig {
    fn default() -> Self {
        Self {
            base_amplitude: 1.0,
            stance_release: -0.05,
            gains: ClassGains::default(),
        }
    }
}

impl ReferenceConfig {
    /// Checks the ranges: a positive amplitude, a release in `[−0.5, 0]`, gains in `(0, 3]`.
    pub fn check(&self) -> Result<()> {
        let bad = |m: String| Err(SuitError::Config(format!("reference: {m}")));
        if !(self.base_amplitude.is_finite() && self.base_amplitude > 0.0) {
            return bad(format!(
                "base-amplitude must be positive, got {}",
                self.base_amplitude
            ));
        }
        if !(-0.5..=0.0).contains(&self.stance_release) {
            return bad(format!(
                "stance-release must be in [-0.5, 0], got {}",
                self.stance_release
            ));
        }
        for (name, g) in [
            ("sa", self.gains.sa),
            ("lg", self.gains.lg),
            ("sd", self.gains.sd),
        ] {
            if !(g > 0.0 && g <= 3.0) {
                return bad(format!("gains.{name} must be in (0, 3], got {g}"));
            }
        }
        Ok(())
    }
}

/// Turns a leg's phase and step class into the motor reference (see the module docs).
#[derive(Debug, Clone)]
pub struct ReferenceGenerator {
    cfg: ReferenceConfig,
}

impl ReferenceGenerator {
    pub fn new(config: ReferenceConfig) -> Result<Self> {
        config.check()?;
        Ok(Self { cfg: config })
    }

    pub fn config(&self) -> &ReferenceConfig {
        &self.cfg
    }

    /// The reference at sample `k` for a leg in `phase`, whose current step was classified as
    /// `class` (level ground when `None`).
    pub fn value(&self, phase: &LegPhase, class: Option<Class>, k: u64) -> f64 {
        let a = self.cfg.base_amplitude;
        match (phase.phase, phase.t2, phase.t3) {
            (GaitPhase::Stance, _, _) => self.cfg.stance_release * a,
            (GaitPhase::Swing, Some(t2), Some(t3)) if k >= t2 && k <= t3 && t3 > t2 => {
                let gain = self.cfg.gains.of(class.unwrap_or(Class::LG));
                let x = (k - t2) as f64 / (t3 - t2) as f64;
                gain * a * (std::f64::consts::PI * x).sin()
            }
            _ => 0.0,
        }
    }
}

#[cfg(test)]
mod suit_tests {
    use super::*;

    fn swing(t2: u64, t3: u64) -> LegPhase {
        LegPhase {
            phase: GaitPhase::Swing,
            progress: Some(0.7),
            t1: Some(0),
            t2: Some(t2),
            t3: Some(t3),
        }
    }

    #[test]
    fn reference_gains_per_class_and_half_sine_shape() {
        let g = ReferenceGenerator::new(ReferenceConfig {
            base_amplitude: 2.0,
            ..Default::default()
        })
        .expect("valid");
        let p = swing(100, 110);
        // Peak at the middle of the swing: gain × amplitude.
        for (class, peak) in [(Class::SA, 2.6), (Class::LG, 2.0), (Class::SD, 1.4)] {
            assert!(
                (g.value(&p, Some(class), 105) - peak).abs() < 1e-12,
                "{class}"
            );
        }
        assert!(
            (g.value(&p, None, 105) - 2.0).abs() < 1e-12,
            "no class: LG gain"
        );
        // Zero at T2 and T3, symmetric, increasing to the middle, zero after T3.
        let v: Vec<f64> = (100..=110)
            .map(|k| g.value(&p, Some(Class::SA), k))
            .collect();
        assert!(v[0].abs() < 1e-12 && v[10].abs() < 1e-12);
        for i in 0..5 {
            assert!((v[i] - v[10 - i]).abs() < 1e-9);
            assert!(v[i + 1] > v[i]);
        }
        assert_eq!(g.value(&p, Some(Class::SA), 111), 0.0);
        // Stance: the release; unknown: nothing.
        let stance = LegPhase {
            phase: GaitPhase::Stance,
            progress: Some(0.2),
            t1: Some(90),
            t2: None,
            t3: None,
        };
        assert!((g.value(&stance, Some(Class::SA), 95) + 0.1).abs() < 1e-12);
        assert_eq!(g.value(&LegPhase::UNKNOWN, Some(Class::SA), 95), 0.0);
    }

    #[test]
    fn reference_config_checks_and_parses_kebab_case() {
        assert!(ReferenceConfig::default().check().is_ok());
        for bad in [
            ReferenceConfig {
                base_amplitude: 0.0,
                ..Default::default()
            },
            ReferenceConfig {
                stance_release: 0.1,
                ..Default::default()
            },
            ReferenceConfig {
                gains: ClassGains {
                    sd: f64::NAN,
                    ..Default::default()
                },
                ..Default::default()
            },
        ] {
            assert!(bad.check().is_err(), "{bad:?}");
            assert!(ReferenceGenerator::new(bad).is_err());
        }
        let c: ReferenceConfig =
            serde_json::from_str(r#"{"base-amplitude": 3.0, "gains": {"sa": 1.5}}"#)
                .expect("parses");
        assert_eq!(c.base_amplitude, 3.0);
        assert_eq!(c.gains.sa, 1.5);
        assert_eq!(c.gains.sd, 0.7);
        assert!(serde_json::from_str::<ReferenceConfig>(r#"{"base_amplitude": 3.0}"#).is_err());
    }
}
