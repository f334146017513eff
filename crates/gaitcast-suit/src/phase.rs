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

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use crate::error::{Result, SuitError};

/// Just below 1, the largest normalised phase reported.
const ALMOST_ONE: f64 = 1.0 - 1e-9;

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

#[cfg(test)]
pub(crate) mod suit_tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use std::f64::consts::{PI, TAU};

    pub(crate) const RATE: f64 = 30.0;

    /// A sinusoidal thigh: `mean + amp·sin(2π·t/period + phase0)`, with its exact velocity.
    pub(crate) fn sine_gait(
        n: usize,
        period_s: f64,
        amp: f64,
        mean: f64,
        phase0: f64,
    ) -> (Vec<f64>, Vec<f64>) {
        let w = TAU / period_s;
        (0..n)
            .map(|i| {
                let t = i as f64 / RATE;
                (
                    mean + amp * (w * t + phase0).sin(),
                    amp * w * (w * t + phase0).cos(),
                )
            })
            .unzip()
    }

    /// Sample times (in samples, fractional) of the maxima (`max == true`) or minima of the
    /// sine in `0..n`.
    fn true_extremes(n: usize, period_s: f64, phase0: f64, max: bool) -> Vec<f64> {
        let target = if max { PI / 2.0 } else { 3.0 * PI / 2.0 };
        let period = period_s * RATE;
        let mut out = Vec::new();
        let mut m = -2.0;
        loop {
            let s = ((target - phase0) / TAU + m) * period;
            if s > n as f64 {
                break;
            }
            if s >= 0.0 {
                out.push(s);
            }
            m += 1.0;
        }
        out
    }

    fn run(
        est: &mut PhaseEstimator,
        angle: &[f64],
        velocity: Option<&[f64]>,
    ) -> Vec<(u64, GaitEvent)> {
        let mut events = Vec::new();
        for (i, &a) in angle.iter().enumerate() {
            let v = velocity.map(|v| v[i]);
            if let Some(e) = est.push(a, v).expect("finite sample") {
                events.push((i as u64, e));
            }
        }
        events
    }

    fn t1s(events: &[(u64, GaitEvent)]) -> Vec<u64> {
        events
            .iter()
            .filter_map(|(_, e)| match e {
                GaitEvent::T1 { sample } => Some(*sample),
                _ => None,
            })
            .collect()
    }

    fn t2s(events: &[(u64, GaitEvent)]) -> Vec<(u64, u64)> {
        events
            .iter()
            .filter_map(|(_, e)| match e {
                GaitEvent::T2 { t2, t3, .. } => Some((*t2, *t3)),
                _ => None,
            })
            .collect()
    }

    fn assert_alternate(events: &[(u64, GaitEvent)]) {
        for pair in events.windows(2) {
            let same = matches!(
                (pair[0].1, pair[1].1),
                (GaitEvent::T1 { .. }, GaitEvent::T1 { .. })
                    | (GaitEvent::T2 { .. }, GaitEvent::T2 { .. })
            );
            assert!(!same, "events do not alternate: {pair:?}");
        }
    }

    /// Every true extreme between the first second and the last five samples is matched by an
    /// event within `tol` samples, and every event after the first second lies within `tol` of
    /// a true extreme.
    fn assert_matches(found: &[u64], truth: &[f64], n: usize, tol: f64, what: &str) {
        let near = |f: f64, set: &[f64]| set.iter().any(|t| (f - t).abs() <= tol);
        let found_f: Vec<f64> = found.iter().map(|&f| f as f64).collect();
        let inner: Vec<f64> = truth
            .iter()
            .copied()
            .filter(|&t| t > RATE && t < n as f64 - 5.0)
            .collect();
        assert!(inner.len() >= 10, "{what}: too few extremes {inner:?}");
        for &t in &inner {
            assert!(
                near(t, &found_f),
                "{what}: no event near the extreme at {t:.2}; events {found:?}"
            );
        }
        for &f in found.iter().filter(|&&f| f as f64 > RATE + tol) {
            assert!(
                near(f as f64, truth),
                "{what}: event at {f} is not near an extreme; extremes {truth:?}"
            );
        }
    }

    /// The events alternate, T1 at every maximum of the sine gait and T2 at every minimum,
    /// within a sample.
    fn assert_at_the_extremes(events: &[(u64, GaitEvent)], n: usize, period: f64, phase0: f64) {
        assert_alternate(events);
        assert_matches(
            &t1s(events),
            &true_extremes(n, period, phase0, true),
            n,
            1.0,
            "T1",
        );
        let t2: Vec<u64> = t2s(events).iter().map(|p| p.0).collect();
        assert_matches(&t2, &true_extremes(n, period, phase0, false), n, 1.0, "T2");
    }

    #[test]
    fn phase_events_at_the_sine_extremes_and_alternating() {
        let (n, period, phase0) = (600, 1.1, 0.3);
        let (angle, velocity) = sine_gait(n, period, 20.0, 8.0, phase0);
        let mut est = PhaseEstimator::new(PhaseConfig::default(), RATE).expect("valid");
        let events = run(&mut est, &angle, Some(&velocity));
        assert_at_the_extremes(&events, n, period, phase0);
        // Detected soon after the event.
        for (at, e) in &events {
            let s = match e {
                GaitEvent::T1 { sample } => *sample,
                GaitEvent::T2 { t2, .. } => *t2,
            };
            assert!(*at >= s && *at - s <= 3, "detected at {at}, event at {s}");
        }
        // The stride estimate converges on the period.
        assert!((est.stride_samples() - period * RATE).abs() <= 1.0);
    }

    #[test]
    fn phase_t3_is_t2_plus_forty_percent_of_the_stride() {
        let (n, period) = (900, 1.3);
        let (angle, velocity) = sine_gait(n, period, 25.0, 10.0, 0.0);
        let mut est = PhaseEstimator::new(PhaseConfig::default(), RATE).expect("valid");
        let events = run(&mut est, &angle, Some(&velocity));
        let swings = t2s(&events);
        assert!(swings.len() >= 15, "{swings:?}");
        // Before two heel strikes the default stride (1.1 s) is used: 0.4 · 33 = 13.2 samples.
        let (t2, t3) = swings[0];
        assert_eq!(t3 - t2, 13, "default stride");
        // Once strides are known, T3 − T2 = 0.4 · 39 samples = 15.6 within a sample.
        for &(t2, t3) in &swings[3..] {
            let expected = 0.4 * period * RATE;
            assert!(
                ((t3 - t2) as f64 - expected).abs() <= 1.0,
                "T3 − T2 = {} against {expected}",
                t3 - t2
            );
        }
    }

    #[test]
    fn phase_is_robust_to_noise_and_wiggles() {
        let (n, period, phase0) = (900, 1.0, 1.0);
        let (mut angle, mut velocity) = sine_gait(n, period, 20.0, 5.0, phase0);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for i in 0..n {
            angle[i] += rng.random_range(-0.8..0.8);
            velocity[i] += rng.random_range(-15.0..15.0);
        }
        let mut est = PhaseEstimator::new(PhaseConfig::default(), RATE).expect("valid");
        let events = run(&mut est, &angle, Some(&velocity));
        assert_alternate(&events);
        // Noise flattens the peaks: within two samples.
        let truth = true_extremes(n, period, phase0, true);
        assert_matches(&t1s(&events), &truth, n, 2.0, "noisy T1");
        let t2: Vec<u64> = t2s(&events).iter().map(|p| p.0).collect();
        let truth = true_extremes(n, period, phase0, false);
        assert_matches(&t2, &truth, n, 2.0, "noisy T2");
        // Standing with sensor noise: no events at all, and the phase becomes unknown.
        let mut still = PhaseEstimator::new(PhaseConfig::default(), RATE).expect("valid");
        for _ in 0..300 {
            let a = 3.0 + rng.random_range(-1.0..1.0);
            let v = rng.random_range(-20.0..20.0);
            assert_eq!(still.push(a, Some(v)).expect("finite"), None);
        }
        assert_eq!(still.phase().phase, GaitPhase::Unknown);
    }

    #[test]
    fn phase_velocity_derived_from_the_angle_when_absent() {
        let (n, period, phase0) = (600, 1.2, 2.0);
        let (angle, _) = sine_gait(n, period, 20.0, 0.0, phase0);
        let mut est = PhaseEstimator::new(PhaseConfig::default(), RATE).expect("valid");
        let events = run(&mut est, &angle, None);
        assert_at_the_extremes(&events, n, period, phase0);
    }

    #[test]
    fn phase_progress_and_state_follow_the_events() {
        let (angle, velocity) = sine_gait(400, 1.0, 20.0, 0.0, 0.0);
        let mut est = PhaseEstimator::new(PhaseConfig::default(), RATE).expect("valid");
        assert_eq!(est.phase(), LegPhase::UNKNOWN);
        let mut seen = [false; 2];
        let mut last_progress = None::<f64>;
        for (i, (&a, &v)) in angle.iter().zip(&velocity).enumerate() {
            let event = est.push(a, Some(v)).expect("finite");
            let p = est.phase();
            match p.phase {
                GaitPhase::Stance => {
                    seen[0] = true;
                    let x = p.progress.expect("known");
                    assert!((0.0..=0.6).contains(&x), "stance progress {x}");
                    assert!(p.t1.is_some() && p.t2.is_none());
                }
                GaitPhase::Swing => {
                    seen[1] = true;
                    let x = p.progress.expect("known");
                    assert!((0.6..1.0).contains(&x), "swing progress {x}");
                    assert!(p.t2.is_some() && p.t3 > p.t2);
                }
                GaitPhase::Unknown => assert!(i < 40, "unknown at {i}"),
            }
            // Progress only grows within a cycle; it restarts at a T1.
            if let (Some(prev), Some(x)) = (last_progress, p.progress)
                && !matches!(event, Some(GaitEvent::T1 { .. }))
            {
                assert!(x >= prev - 1e-12, "progress went back at {i}: {prev} → {x}");
            }
            last_progress = p.progress;
        }
        assert!(seen[0] && seen[1]);
    }

    #[test]
    fn phase_config_checks_and_rejects_non_finite_samples() {
        assert!(PhaseConfig::default().check().is_ok());
        let bad = [
            PhaseConfig {
                swing_fraction: 1.0,
                ..Default::default()
            },
            PhaseConfig {
                min_stride_s: 2.0,
                ..Default::default()
            },
            PhaseConfig {
                refractory_s: f64::NAN,
                ..Default::default()
            },
            PhaseConfig {
                derive_span: 0,
                ..Default::default()
            },
        ];
        for c in bad {
            assert!(c.check().is_err(), "{c:?}");
        }
        assert!(PhaseEstimator::new(PhaseConfig::default(), 0.0).is_err());
        let mut est = PhaseEstimator::new(PhaseConfig::default(), RATE).expect("valid");
        assert!(est.push(f64::NAN, None).is_err());
        assert!(est.push(1.0, Some(f64::INFINITY)).is_err());
        assert_eq!(est.samples_seen(), 0);
    }

    /// The raw HuGaDB folder beside the checkout (`../shared/datasets/hugadb-v1`;
    /// `GAITCAST_HUGADB` overrides it). The recordings are part of the checkout's surroundings
    /// here and in CI, so a missing folder fails the test, naming the path, rather than letting
    /// it pass without checking anything.
    fn hugadb_dir() -> std::path::PathBuf {
        let dir = match std::env::var_os("GAITCAST_HUGADB") {
            Some(p) => std::path::PathBuf::from(p),
            // The checkout at run time, not only at compile time: a shared build cache may hold
            // a test binary built in another clone.
            None => std::path::PathBuf::from(
                std::env::var_os("CARGO_MANIFEST_DIR")
                    .unwrap_or_else(|| env!("CARGO_MANIFEST_DIR").into()),
            )
            .join("../../../shared/datasets/hugadb-v1"),
        };
        assert!(
            dir.join("files.tsv").is_file(),
            "HuGaDB v1 is missing at {} (../shared/datasets/hugadb-v1 beside the workspace, or \
             set GAITCAST_HUGADB): this test needs the real recordings",
            dir.display()
        );
        dir
    }

    /// On real recordings: during level walking (runs of LG labels of at least 6 s, their first
    /// and last second dropped), each leg's heel strikes come at a human cadence.
    #[test]
    fn phase_cadence_on_real_hugadb_walking() {
        use gaitcast_data::hugadb::{ImportOptions, convert, parse_file};
        use gaitcast_data::{Class, Label};
        let dir = hugadb_dir();
        let files = [
            "HuGaDB_v1_various_01_04.txt",
            "HuGaDB_v1_various_01_05.txt",
            "HuGaDB_v1_various_04_04.txt",
            "HuGaDB_v1_various_06_05.txt",
            "HuGaDB_v1_various_07_05.txt",
        ];
        let mut checked = 0;
        for file in files {
            let raw = parse_file(&dir.join(file)).expect("a real file parses");
            let Some(seq) = convert(&raw, &ImportOptions::default())
                .expect("converts")
                .sequence
            else {
                continue;
            };
            let rate = seq.rate_hz;
            // LG runs of at least 6 s.
            let mut runs = Vec::new();
            let mut start = None;
            for (i, l) in seq.labels.iter().chain([&Label::Excluded]).enumerate() {
                match (start, *l == Label::Class(Class::LG)) {
                    (None, true) => start = Some(i),
                    (Some(s), false) => {
                        if (i - s) as f64 >= 6.0 * rate {
                            runs.push((s + rate as usize, i - rate as usize));
                        }
                        start = None;
                    }
                    _ => {}
                }
            }
            for side in ["left", "right"] {
                let angle = seq.feature(&format!("{side}_thigh_angle")).expect("angle");
                let velocity = seq.feature(&format!("{side}_thigh_velocity"));
                for derived in [false, true] {
                    let mut est = PhaseEstimator::new(PhaseConfig::default(), rate).expect("ok");
                    let mut t1 = Vec::new();
                    for (i, &a) in angle.iter().enumerate() {
                        let v = velocity.filter(|_| !derived).map(|v| f64::from(v[i]));
                        if let Some(GaitEvent::T1 { sample }) =
                            est.push(f64::from(a), v).expect("finite")
                        {
                            t1.push(sample as usize);
                        }
                    }
                    for &(a, b) in &runs {
                        let n = t1.iter().filter(|&&s| s >= a && s < b).count();
                        let cadence = n as f64 / ((b - a) as f64 / rate);
                        println!(
                            "{} {side} derived={derived} {:.1}-{:.1} s: {n} strides, {cadence:.2}/s",
                            seq.id,
                            a as f64 / rate,
                            b as f64 / rate
                        );
                        assert!(
                            (0.6..=1.6).contains(&cadence),
                            "{} {side} (derived velocity: {derived}), {:.1}-{:.1} s: {cadence:.2} \
                             strides/s",
                            seq.id,
                            a as f64 / rate,
                            b as f64 / rate
                        );
                        checked += 1;
                    }
                }
            }
        }
        assert!(checked >= 8, "only {checked} walking runs checked");
    }
}
