//! Online gait-phase estimation for one leg, from the thigh angle and its angular velocity.
//!
//! The paper's controller (Sec. III, "Closed-loop controller") needs three instants per stride:
//!
//! - **T1**, the start of stance (heel strike), where the thigh is at its maximum flexion: the
//!   thigh velocity crosses from positive (flexing) to negative (extending);
//! - **T2**, the transition to swing (toe-off), where the thigh is at its maximum extension: the
//!   velocity crosses from negative to positive;
//! - **T3**, the end of swing, *predicted* at T2 as `T2 + swing_fraction × stride`, since swing is
//!   about 40 % of the gait cycle (Winter); the stride is the median of the last few T1 → T1
//!   intervals, or a default before one is known.
//!
//! # Detection
//!
//! A zero crossing of a noisy velocity is not an event, so [`PhaseEstimator`] runs a Schmitt
//! trigger on the velocity: the state turns *positive* when the velocity exceeds
//! `+velocity_hysteresis_dps` and *negative* when it falls below `−velocity_hysteresis_dps`.
//! While positive it tracks the sample of the largest angle, while negative the smallest; a
//! positive → negative turn proposes that maximum as T1, a negative → positive turn proposes the
//! minimum as T2. So an event is placed at the extreme of the angle (to the sample), and it is
//! *detected* a few samples later, when the velocity has clearly turned.
//!
//! A proposal is accepted only when
//!
//! 1. it alternates with the last accepted event (T1, T2, T1, …; a proposal of the kind just
//!    accepted is ignored);
//! 2. it lies at least `refractory_s` after the last accepted event;
//! 3. the swing is large enough: the angle differs from the last accepted (opposite) event by at
//!    least `min_swing_deg`, or, when there is none in the last `max_stride_s`, from the running
//!    midline by half of that;
//! 4. it lies on the right side of the running midline (an exponential mean of the angle with
//!    time constant `midline_tau_s`): T1 above, T2 below.
//!
//! When the velocity is not measured it is derived from the angle, as the backward difference
//! over `derive_span` samples.
//!
//! # Phase
//!
//! After each sample, [`PhaseEstimator::phase`] reports the current [`LegPhase`]: stance
//! between an accepted T1 and the next T2, swing after T2, unknown before the first event and
//! after `stale_s` without one (standing). The normalised phase runs over one gait cycle from T1:
//! stance maps to `[0, 1 − swing_fraction)` by the elapsed time over the stride, swing to
//! `[1 − swing_fraction, 1)` by the elapsed time over the predicted swing `T2 → T3` (and stays
//! just below 1 after T3 until the next T1).

mod config;
mod estimator;

pub use config::PhaseConfig;
pub use estimator::PhaseEstimator;

use serde::{Deserialize, Serialize};

/// Where a leg is in its gait cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GaitPhase {
    /// Before the first event, or no event for `stale_s`.
    Unknown,
    /// Between T1 and T2: the foot is on the ground.
    Stance,
    /// From T2: the leg swings forward (until the next T1).
    Swing,
}

impl GaitPhase {
    /// `unknown`, `stance` or `swing`.
    pub fn name(self) -> &'static str {
        match self {
            GaitPhase::Unknown => "unknown",
            GaitPhase::Stance => "stance",
            GaitPhase::Swing => "swing",
        }
    }
}

/// The phase of one leg after a sample. Sample indices count from the estimator's first sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegPhase {
    pub phase: GaitPhase,
    /// Normalised phase in `[0, 1)` from T1 (see the module docs); `None` when unknown.
    pub progress: Option<f64>,
    /// T1 of the current stride (stance, or the swing that followed it).
    pub t1: Option<u64>,
    /// T2 of the current swing.
    pub t2: Option<u64>,
    /// Predicted T3 of the current swing.
    pub t3: Option<u64>,
}

impl LegPhase {
    /// The unknown phase.
    pub const UNKNOWN: LegPhase = LegPhase {
        phase: GaitPhase::Unknown,
        progress: None,
        t1: None,
        t2: None,
        t3: None,
    };
}

/// An accepted event. It is reported at the sample where it is detected, which is a few samples
/// after the event itself.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GaitEvent {
    /// Start of stance (maximum flexion) at `sample`.
    T1 { sample: u64 },
    /// Transition to swing (maximum extension) at `t2`, the predicted end of swing `t3`, and the
    /// T1 that began this stride when one was accepted within `max_stride_s` before.
    T2 { t1: Option<u64>, t2: u64, t3: u64 },
}

#[cfg(test)]
pub(crate) mod suit_tests;
