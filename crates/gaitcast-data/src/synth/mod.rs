//! The paper-protocol synthetic generator.
//!
//! The paper's dataset (Sec. IV-D) is five participants, each walking six sequences: three routes
//! through a staircase of ten ramps (ten steps each) and a level corridor, once with the exosuit
//! off and once with it on, in an order randomised per participant. Two IMUs give the left and
//! right thighs' sagittal angles; a hand-held switch gives the walking mode. This module produces
//! data of that form, deterministically for a seed, so that every later stage can be built and
//! tested without the recordings.
//!
//! # Routes
//!
//! | route | sections |
//! |-------|----------|
//! | 1 | 10 ramps up, 140 m level, 10 ramps down |
//! | 2 | 10 ramps down, 40 m level, 10 ramps up |
//! | 3 | 8 ramps down, 70 m level, 2 up, 2 down, 70 m level, 8 up |
//!
//! A ramp is 10 steps, i.e. 5 strides. Between two ramps of one staircase, and between two
//! staircase sections that follow each other (the turn at the top in route 3), there is a
//! landing with a turn: 1 or 2 strides of level-like gait at reduced speed and amplitude. Level
//! sections last `round(metres / stride length)` strides. Each sequence begins and ends with
//! 3–5 s of quiet standing. Sequence ids are `<user>-r<route>-exo-<on|off>`, for instance
//! `u01-r1-exo-off`; the `condition` is `exo-on` or `exo-off`.
//!
//! # Kinematic model
//!
//! Time is carried by one gait phase `φ` (in strides) for the left leg; the right leg uses
//! `φ + 0.5`, half a cycle apart. Every stride `k` of the route has its own parameter set (mode
//! shape, per-user scaling, per-stride jitter, cadence); the parameters at phase `x` are a
//! smoothstep interpolation between the sets of the strides whose centres bracket `x`, so any
//! change, a mode change included, takes exactly one stride and is C¹ (no jumps in the angle or
//! its rate). Within that, one leg's hip flexion angle (degrees, positive = flexion) is
//!
//! `θ(x) = m + a₁·cos 2π(x − p₁) + a₂·cos 4π(x − p₂)`
//!
//! with `x = 0` at heel strike, and the phase advances at the interpolated cadence,
//! `dφ/dt = f(φ)`. The mode shapes (`mode_shape`) are:
//!
//! | mode | m (°) | a₁ (°) | p₁ | a₂ (°) | p₂ | cadence (stride/s) | range |
//! |------|-------|--------|----|--------|----|--------------------|-------|
//! | SA   | 30    | 27.5   | 0.00 | 3.5  | 0.30 | 0.80 | ≈ 0…+57° |
//! | LG   | 7     | 19.5   | 0.92 | 3.5  | 0.23 | 1.00 | ≈ −15…+25° |
//! | SD   | 15    | 14.0   | 0.80 | 3.0  | 0.42 | 0.95 | ≈ 0…+30° |
//!
//! The phases differ on purpose: SA peaks at foot contact (the leg is lifted onto the next step),
//! LG late in swing, SD earlier in swing with a shorter, flatter stance extension. Landings use
//! the LG shape at 75 % amplitude and 80 % cadence; standing has zero amplitude at a per-leg
//! posture angle (user offset + 0…4°). The level stride length is 1.4 m (140 m ≈ 100 strides).
//!
//! # Variation
//!
//! - Per user, fixed from the seed: amplitude scale 1 ± 0.15, cadence scale 1 ± 0.10, flexion
//!   offset ± 5°, left/right amplitude asymmetry ± 4 % (left × (1 + α), right × (1 − α)),
//!   stride length 1.4 m ± 5 %, and the exosuit's effect, a gain `g` in 3–6 %.
//! - Per stride: cadence and amplitude jitter, Gaussian with 3 % standard deviation (clamped at
//!   three deviations).
//! - Exosuit on: amplitudes × (1 + g) and the mean raised by `g·a₁`, so the stance extension
//!   stays where it was and the swing flexion peak grows by about `g` of the range.
//!
//! # Sensor model
//!
//! Each angle column is the clean angle plus a slow drift plus white noise (σ = 0.5°). The drift
//! is what an orientation filter leaves of a gyro bias: the bias rate `r` is an
//! Ornstein–Uhlenbeck process (stationary σ = 0.05 °/s, τ = 30 s) and the drift integrates it
//! with a leak (τ = 120 s), `d' = r − d/120`, which gives a stationary spread of about 2.7°,
//! reached over minutes. Each velocity column is the analytic derivative of clean angle + drift
//! plus white noise (σ = 5 °/s), i.e. what a gyro would measure.
//!
//! # Labels
//!
//! The ground truth imitates the manual switch: the route's sections are SA, LG or SD, a whole
//! staircase (its ramps and the landings between them) taking one class. The participant presses
//! the switch after the true transition (the first stride of the new section) with a human delay
//! drawn per press, uniform in 0.2–0.6 s; the previous class is kept until then. Standing at the
//! start and the end is [`Label::Excluded`], cut exactly at walk onset and walk end (the
//! experimenter trims those, no switch involved), so `Excluded` coincides with the standing
//! activity code. The `activity` column holds the true route segment per sample, see
//! [`ROUTE_CODES`].
//!
//! # Randomness
//!
//! One [`ChaCha8Rng`] per user, seeded from the configuration's seed on stream `user index + 1`,
//! so that user `uNN` is the same whatever the number of users; each sequence draws its own
//! generator from the user's. Gaussian draws use Box–Muller.

mod draws;
mod gait;
mod protocol;
mod sensor;
mod sequence;
mod write;

pub use write::write;

use crate::schema::{Label, Sequence, UserId};
use draws::Draws;
use gait::UserParams;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use sequence::generate_sequence;

/// Activity code: level walking.
pub const ACT_LEVEL: u16 = 1;
/// Activity code: a stair ramp, ascending.
pub const ACT_STAIR_ASCENT: u16 = 2;
/// Activity code: a stair ramp, descending.
pub const ACT_STAIR_DESCENT: u16 = 3;
/// Activity code: a landing with a turn, between ramps or staircase sections.
pub const ACT_LANDING: u16 = 4;
/// Activity code: quiet standing at the start or end of a sequence.
pub const ACT_STANDING: u16 = 5;

/// The `activity` codes the generator writes per sample, with their names. They record the true
/// route segment (left leg's stride), not the switch label.
pub const ROUTE_CODES: [(u16, &str); 5] = [
    (ACT_LEVEL, "level"),
    (ACT_STAIR_ASCENT, "stair ascent ramp"),
    (ACT_STAIR_DESCENT, "stair descent ramp"),
    (ACT_LANDING, "landing/turn"),
    (ACT_STANDING, "standing"),
];

/// The activity codes and their names, as [`ROUTE_CODES`].
pub fn activity_names() -> Vec<(u16, &'static str)> {
    ROUTE_CODES.to_vec()
}

/// What to generate.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthConfig {
    /// Number of participants, `u01`, `u02`, …; six sequences each.
    pub users: usize,
    pub seed: u64,
    /// Sample rate in Hz (the paper's pipeline runs at 30 Hz).
    pub rate_hz: f64,
}

impl Default for SynthConfig {
    /// The paper's size: five users at 30 Hz.
    fn default() -> Self {
        Self {
            users: 5,
            seed: 0,
            rate_hz: 30.0,
        }
    }
}

/// Above this the generator refuses: no thigh IMU in this setting samples faster, and the
/// sequences' memory grows with the rate (a typo such as 30000 would ask for gigabytes).
pub const MAX_RATE_HZ: f64 = 1000.0;

impl SynthConfig {
    /// Checks the configuration: at least one user, a finite rate in (0, [`MAX_RATE_HZ`]].
    pub fn validate(&self) -> Result<(), String> {
        if self.users == 0 {
            return Err("synthetic data needs at least one user".to_string());
        }
        if !self.rate_hz.is_finite() || self.rate_hz <= 0.0 {
            return Err(format!(
                "sample rate must be a positive number of Hz, got {}",
                self.rate_hz
            ));
        }
        if self.rate_hz > MAX_RATE_HZ {
            return Err(format!(
                "sample rate {} Hz is above the generator's limit of {MAX_RATE_HZ} Hz",
                self.rate_hz
            ));
        }
        Ok(())
    }
}

/// Generates the protocol's sequences: per user, six, in that user's randomised walking order.
pub fn generate(cfg: &SynthConfig) -> Result<Vec<Sequence>, String> {
    Ok(generate_with_truth(cfg)?
        .into_iter()
        .map(|g| g.sequence)
        .collect())
}

// ---------------------------------------------------------------------------------------------
// Internals, also the tests' window onto the ground truth
// ---------------------------------------------------------------------------------------------

/// A generated sequence with what the generator knows and the data does not say.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Generated {
    pub sequence: Sequence,
    pub truth: Truth,
}

/// The true timeline of one sequence.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Truth {
    /// Route number, 1–3.
    pub route: usize,
    /// Time (s) at which the left leg's phase starts stride `k`; one more entry than strides,
    /// the last being the end of the final stride.
    pub stride_starts_s: Vec<f64>,
    /// The activity code of each stride.
    pub stride_activity: Vec<u16>,
    /// Each section change, in order, including walk onset and walk end.
    pub transitions: Vec<TrueTransition>,
}

/// One change of section: when it truly happened, and when the label changed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct TrueTransition {
    pub time_s: f64,
    pub press_s: f64,
    pub from: Label,
    pub to: Label,
}

/// [`generate`], with the ground truth of each sequence.
pub(crate) fn generate_with_truth(cfg: &SynthConfig) -> Result<Vec<Generated>, String> {
    cfg.validate()?;
    let mut out = Vec::with_capacity(cfg.users * 6);
    for u in 0..cfg.users {
        let user_id = UserId::new(format!("u{:02}", u + 1))?;
        // One stream per user: adding users leaves the earlier ones unchanged.
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        rng.set_stream(u as u64 + 1);
        let mut draws = Draws::new(rng);
        let user = UserParams::draw(&mut draws);

        let mut order: Vec<(usize, bool)> = (1..=3)
            .flat_map(|route| [(route, false), (route, true)])
            .collect();
        order.shuffle(&mut draws.rng);
        for (route, exo) in order {
            let mut seq_draws = draws.child();
            out.push(generate_sequence(
                &user_id,
                &user,
                route,
                exo,
                cfg.rate_hz,
                &mut seq_draws,
            )?);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests;
