//! The per-leg estimator: the velocity's Schmitt trigger, the acceptance of proposed events, the
//! stride estimate and the phase reported after each sample (see the module doc of [`super`]).

use std::collections::VecDeque;

use super::{GaitEvent, GaitPhase, LegPhase, PhaseConfig};
use crate::error::{Result, SuitError};

/// Just below 1, the largest normalised phase reported.
const ALMOST_ONE: f64 = 1.0 - 1e-9;

#[derive(Debug, Clone, Copy, PartialEq)]
struct Extreme {
    sample: u64,
    angle: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Trigger {
    Idle,
    Positive,
    Negative,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Last {
    None,
    T1,
    T2,
}

/// The per-leg online estimator of T1, T2, T3 and the gait phase (see the module docs).
#[derive(Debug, Clone)]
pub struct PhaseEstimator {
    cfg: PhaseConfig,
    rate_hz: f64,
    /// Index of the next sample.
    next: u64,
    /// The last `derive_span + 1` angles, for a derived velocity.
    angles: VecDeque<f64>,
    midline: Option<f64>,
    alpha: f64,
    trigger: Trigger,
    /// The extreme of the current trigger state: a maximum while positive, a minimum while
    /// negative.
    extreme: Option<Extreme>,
    last: Last,
    last_t1: Option<Extreme>,
    last_t2: Option<Extreme>,
    t3: Option<u64>,
    /// The T1 of the current swing, as reported with its T2.
    swing_t1: Option<u64>,
    /// Recent strides in samples, oldest first.
    strides: VecDeque<f64>,
}

impl PhaseEstimator {
    /// An estimator for samples at `rate_hz`.
    pub fn new(config: PhaseConfig, rate_hz: f64) -> Result<Self> {
        config.check()?;
        if !(rate_hz.is_finite() && rate_hz > 0.0) {
            return Err(SuitError::Config(format!(
                "phase: the sample rate must be positive, got {rate_hz}"
            )));
        }
        let alpha = 1.0 - (-1.0 / (config.midline_tau_s * rate_hz)).exp();
        Ok(Self {
            angles: VecDeque::with_capacity(config.derive_span + 1),
            strides: VecDeque::with_capacity(config.stride_history),
            cfg: config,
            rate_hz,
            next: 0,
            midline: None,
            alpha,
            trigger: Trigger::Idle,
            extreme: None,
            last: Last::None,
            last_t1: None,
            last_t2: None,
            t3: None,
            swing_t1: None,
        })
    }

    /// Feeds one sample: the thigh angle (deg, flexion positive) and, when measured, its
    /// velocity (deg/s). Returns the event detected at this sample, if any. Non-finite values are
    /// an error and leave the estimator unchanged.
    pub fn push(&mut self, angle_deg: f64, velocity_dps: Option<f64>) -> Result<Option<GaitEvent>> {
        if !angle_deg.is_finite() || velocity_dps.is_some_and(|v| !v.is_finite()) {
            return Err(SuitError::Input(format!(
                "sample {}: thigh angle {angle_deg} and velocity {velocity_dps:?} must be finite",
                self.next
            )));
        }
        let k = self.next;
        self.next += 1;
        if self.angles.len() > self.cfg.derive_span {
            self.angles.pop_front();
        }
        self.angles.push_back(angle_deg);
        let velocity = velocity_dps.unwrap_or_else(|| self.derived_velocity());
        let midline = match self.midline {
            None => angle_deg,
            Some(m) => m + self.alpha * (angle_deg - m),
        };
        self.midline = Some(midline);

        let here = Extreme {
            sample: k,
            angle: angle_deg,
        };
        let h = self.cfg.velocity_hysteresis_dps;
        let mut event = None;
        if velocity > h && self.trigger != Trigger::Positive {
            if self.trigger == Trigger::Negative {
                self.track(here);
                event = self.propose_t2(midline);
            }
            self.trigger = Trigger::Positive;
            self.extreme = Some(here);
        } else if velocity < -h && self.trigger != Trigger::Negative {
            if self.trigger == Trigger::Positive {
                self.track(here);
                event = self.propose_t1(midline);
            }
            self.trigger = Trigger::Negative;
            self.extreme = Some(here);
        } else {
            self.track(here);
        }
        Ok(event)
    }

    /// The phase after the last sample pushed.
    pub fn phase(&self) -> LegPhase {
        let Some(k) = self.next.checked_sub(1) else {
            return LegPhase::UNKNOWN;
        };
        let stale = (self.cfg.stale_s * self.rate_hz).round() as u64;
        let sf = self.cfg.swing_fraction;
        match (self.last, self.last_t1, self.last_t2, self.t3) {
            (Last::T1, Some(t1), _, _) if k - t1.sample <= stale => {
                let elapsed = (k - t1.sample) as f64 / self.stride_samples();
                LegPhase {
                    phase: GaitPhase::Stance,
                    progress: Some(elapsed.clamp(0.0, (1.0 - sf) * ALMOST_ONE)),
                    t1: Some(t1.sample),
                    t2: None,
                    t3: None,
                }
            }
            (Last::T2, _, Some(t2), Some(t3)) if k - t2.sample <= stale => {
                let swing = (t3.saturating_sub(t2.sample)).max(1) as f64;
                let within = ((k - t2.sample) as f64 / swing).clamp(0.0, 1.0);
                LegPhase {
                    phase: GaitPhase::Swing,
                    progress: Some(((1.0 - sf) + sf * within).min(ALMOST_ONE)),
                    t1: self.swing_t1,
                    t2: Some(t2.sample),
                    t3: Some(t3),
                }
            }
            _ => LegPhase::UNKNOWN,
        }
    }

    /// The current stride estimate in samples: the median of the recent strides, or the default.
    pub fn stride_samples(&self) -> f64 {
        if self.strides.is_empty() {
            return self.cfg.default_stride_s * self.rate_hz;
        }
        let mut s: Vec<f64> = self.strides.iter().copied().collect();
        s.sort_by(f64::total_cmp);
        let n = s.len();
        if n % 2 == 1 {
            s[n / 2]
        } else {
            0.5 * (s[n / 2 - 1] + s[n / 2])
        }
    }

    /// The running midline of the angle (deg), once a sample has been seen.
    pub fn midline(&self) -> Option<f64> {
        self.midline
    }

    /// Samples pushed so far.
    pub fn samples_seen(&self) -> u64 {
        self.next
    }

    pub fn config(&self) -> &PhaseConfig {
        &self.cfg
    }

    /// The backward difference over the angles kept (0 before the second sample).
    fn derived_velocity(&self) -> f64 {
        match (self.angles.front(), self.angles.back()) {
            (Some(first), Some(last)) if self.angles.len() >= 2 => {
                (last - first) * self.rate_hz / (self.angles.len() - 1) as f64
            }
            _ => 0.0,
        }
    }

    /// Updates the extreme of the current trigger state with `here`.
    fn track(&mut self, here: Extreme) {
        let better = match (self.trigger, self.extreme) {
            (Trigger::Idle, _) => false,
            (_, None) => true,
            (Trigger::Positive, Some(e)) => here.angle > e.angle,
            (Trigger::Negative, Some(e)) => here.angle < e.angle,
        };
        if better {
            self.extreme = Some(here);
        }
    }

    fn samples(&self, seconds: f64) -> u64 {
        (seconds * self.rate_hz).round() as u64
    }

    /// Whether `candidate` passes the refractory and the amplitude tests against the last
    /// accepted event `previous` of the opposite kind; `sign` is +1 for a T1, −1 for a T2.
    fn acceptable(
        &self,
        candidate: Extreme,
        previous: Option<Extreme>,
        midline: f64,
        sign: f64,
    ) -> bool {
        let last_event = [self.last_t1, self.last_t2]
            .into_iter()
            .flatten()
            .map(|e| e.sample)
            .max();
        if let Some(last) = last_event
            && candidate.sample < last + self.samples(self.cfg.refractory_s)
        {
            return false;
        }
        if sign * (candidate.angle - midline) <= 0.0 {
            return false;
        }
        match previous {
            Some(p) if candidate.sample - p.sample <= self.samples(self.cfg.max_stride_s) => {
                sign * (candidate.angle - p.angle) >= self.cfg.min_swing_deg
            }
            _ => sign * (candidate.angle - midline) >= 0.5 * self.cfg.min_swing_deg,
        }
    }

    fn propose_t1(&mut self, midline: f64) -> Option<GaitEvent> {
        let candidate = self.extreme?;
        if self.last == Last::T1 || !self.acceptable(candidate, self.last_t2, midline, 1.0) {
            return None;
        }
        if let Some(prev) = self.last_t1 {
            let stride = (candidate.sample - prev.sample) as f64;
            let (lo, hi) = (
                self.cfg.min_stride_s * self.rate_hz,
                self.cfg.max_stride_s * self.rate_hz,
            );
            if (lo..=hi).contains(&stride) {
                if self.strides.len() == self.cfg.stride_history {
                    self.strides.pop_front();
                }
                self.strides.push_back(stride);
            }
        }
        self.last = Last::T1;
        self.last_t1 = Some(candidate);
        self.t3 = None;
        self.swing_t1 = None;
        Some(GaitEvent::T1 {
            sample: candidate.sample,
        })
    }

    fn propose_t2(&mut self, midline: f64) -> Option<GaitEvent> {
        let candidate = self.extreme?;
        if self.last == Last::T2 || !self.acceptable(candidate, self.last_t1, midline, -1.0) {
            return None;
        }
        let t2 = candidate.sample;
        let swing = (self.cfg.swing_fraction * self.stride_samples())
            .round()
            .max(1.0) as u64;
        let t3 = t2 + swing;
        let max_stride = self.samples(self.cfg.max_stride_s);
        let t1 = self
            .last_t1
            .map(|e| e.sample)
            .filter(|&t1| t2 - t1 <= max_stride);
        self.last = Last::T2;
        self.last_t2 = Some(candidate);
        self.t3 = Some(t3);
        self.swing_t1 = t1;
        Some(GaitEvent::T2 { t1, t2, t3 })
    }
}
