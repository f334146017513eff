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

use crate::schema::{Class, Label, Sequence, UserId, thigh_features};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::TAU;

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
// Parameters
// ---------------------------------------------------------------------------------------------

/// One mode's gait-cycle shape, before per-user scaling.
#[derive(Debug, Clone, Copy)]
struct Shape {
    /// Mean angle over the cycle, degrees.
    mean: f64,
    /// First-harmonic amplitude (degrees) and the phase of its peak (cycles).
    a1: f64,
    p1: f64,
    /// Second-harmonic amplitude (degrees) and phase; it sets the timing asymmetry between
    /// stance and swing.
    a2: f64,
    p2: f64,
    /// Strides per second.
    cadence: f64,
}

/// The shape of each walking mode (see the table in the module doc).
fn mode_shape(class: Class) -> Shape {
    match class {
        Class::SA => Shape {
            mean: 30.0,
            a1: 27.5,
            p1: 0.00,
            a2: 3.5,
            p2: 0.30,
            cadence: 0.80,
        },
        Class::LG => Shape {
            mean: 7.0,
            a1: 19.5,
            p1: 0.92,
            a2: 3.5,
            p2: 0.23,
            cadence: 1.00,
        },
        Class::SD => Shape {
            mean: 15.0,
            a1: 14.0,
            p1: 0.80,
            a2: 3.0,
            p2: 0.42,
            cadence: 0.95,
        },
    }
}

/// Strides per ramp: 10 steps.
const STRIDES_PER_RAMP: usize = 5;
/// Landings: LG shape, slower and smaller (a turn on a small platform).
const LANDING_AMPLITUDE: f64 = 0.75;
const LANDING_CADENCE: f64 = 0.80;
/// Standing at each end: this many phase units, stretched to a duration in the range below.
const STANDING_STRIDES: usize = 3;
const STANDING_SECONDS: (f64, f64) = (3.0, 5.0);
/// Posture while standing, above the user's offset, per leg.
const STANDING_POSTURE_DEG: (f64, f64) = (0.0, 4.0);
/// Level stride length.
const STRIDE_LENGTH_M: f64 = 1.4;

/// Per-user spreads (uniform, ±).
const USER_AMPLITUDE_SPREAD: f64 = 0.15;
const USER_CADENCE_SPREAD: f64 = 0.10;
const USER_OFFSET_SPREAD_DEG: f64 = 5.0;
const USER_ASYMMETRY_SPREAD: f64 = 0.04;
const USER_STRIDE_LENGTH_SPREAD: f64 = 0.05;
/// The exosuit's swing-flexion gain, uniform per user.
const EXO_GAIN: (f64, f64) = (0.03, 0.06);

/// Per-stride jitter (Gaussian σ, relative), clamped at three σ so no stride is absurd.
const STRIDE_CADENCE_JITTER: f64 = 0.03;
const STRIDE_AMPLITUDE_JITTER: f64 = 0.03;

/// Sensor model.
const ANGLE_NOISE_DEG: f64 = 0.5;
const VELOCITY_NOISE_DEG_S: f64 = 5.0;
const BIAS_RATE_SD_DEG_S: f64 = 0.05;
const BIAS_RATE_TAU_S: f64 = 30.0;
const DRIFT_LEAK_TAU_S: f64 = 120.0;

/// Human delay of each switch press, uniform.
const SWITCH_DELAY_S: (f64, f64) = (0.2, 0.6);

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

/// Fixed per user.
#[derive(Debug, Clone, Copy)]
struct UserParams {
    amplitude: f64,
    cadence: f64,
    offset_deg: f64,
    /// Left amplitude × (1 + asymmetry), right × (1 − asymmetry).
    asymmetry: f64,
    stride_length_m: f64,
    exo_gain: f64,
}

impl UserParams {
    fn draw(d: &mut Draws) -> Self {
        Self {
            amplitude: 1.0 + d.spread(USER_AMPLITUDE_SPREAD),
            cadence: 1.0 + d.spread(USER_CADENCE_SPREAD),
            offset_deg: d.spread(USER_OFFSET_SPREAD_DEG),
            asymmetry: d.spread(USER_ASYMMETRY_SPREAD),
            stride_length_m: STRIDE_LENGTH_M * (1.0 + d.spread(USER_STRIDE_LENGTH_SPREAD)),
            exo_gain: d.uniform(EXO_GAIN.0, EXO_GAIN.1),
        }
    }

    fn leg_scale(&self, leg: usize) -> f64 {
        if leg == 0 {
            1.0 + self.asymmetry
        } else {
            1.0 - self.asymmetry
        }
    }
}

/// The random source of one user or sequence: a ChaCha stream and Box–Muller normals (the second
/// value of each pair is kept for the next call).
#[derive(Debug, Clone)]
struct Draws {
    rng: ChaCha8Rng,
    spare: Option<f64>,
}

impl Draws {
    fn new(rng: ChaCha8Rng) -> Self {
        Self { rng, spare: None }
    }

    /// A child source for one sequence, so its draws do not depend on how many its siblings
    /// made.
    fn child(&mut self) -> Self {
        Self::new(ChaCha8Rng::seed_from_u64(self.rng.random::<u64>()))
    }

    /// Uniform in [lo, hi].
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.rng.random_range(lo..=hi)
    }

    /// Uniform in ±`half`.
    fn spread(&mut self, half: f64) -> f64 {
        self.uniform(-half, half)
    }

    /// Standard normal.
    fn normal(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        // 1 − U lies in (0, 1], so the logarithm is finite.
        let u1 = 1.0 - self.rng.random::<f64>();
        let u2 = self.rng.random::<f64>();
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (TAU * u2).sin_cos();
        self.spare = Some(r * s);
        r * c
    }

    /// A relative jitter factor 1 + σ·z, z clamped to ±3.
    fn jitter(&mut self, sigma: f64) -> f64 {
        1.0 + sigma * self.normal().clamp(-3.0, 3.0)
    }
}

/// A section of a route.
#[derive(Debug, Clone, Copy)]
enum Section {
    Stairs { class: Class, ramps: usize },
    Level { metres: f64 },
}

fn route_sections(route: usize) -> Vec<Section> {
    use Section::{Level, Stairs};
    let up = |ramps| Stairs {
        class: Class::SA,
        ramps,
    };
    let down = |ramps| Stairs {
        class: Class::SD,
        ramps,
    };
    match route {
        1 => vec![up(10), Level { metres: 140.0 }, down(10)],
        2 => vec![down(10), Level { metres: 40.0 }, up(10)],
        _ => vec![
            down(8),
            Level { metres: 70.0 },
            up(2),
            down(2),
            Level { metres: 70.0 },
            up(8),
        ],
    }
}

/// Harmonic coefficients of one leg's stride, `[m, c₁, s₁, c₂, s₂]` for
/// `θ = m + c₁ cos 2πx + s₁ sin 2πx + c₂ cos 4πx + s₂ sin 4πx`. Cartesian rather than
/// amplitude/phase so that interpolating two strides is linear and its derivative is simple.
type Coeffs = [f64; 5];

/// One stride of the plan.
#[derive(Debug, Clone, Copy)]
struct Stride {
    activity: u16,
    cadence: f64,
    legs: [Coeffs; 2],
}

/// The strides of one sequence and where its labelled sections begin.
struct Plan {
    strides: Vec<Stride>,
    /// (first stride, label) of each section, standing included.
    sections: Vec<(usize, Label)>,
}

struct PlanBuilder<'a> {
    user: &'a UserParams,
    exo: bool,
    plan: Plan,
}

impl PlanBuilder<'_> {
    /// Appends `n` walking strides of `shape`, scaled by `amp` and `cad`, with per-stride jitter.
    fn walk(&mut self, n: usize, shape: Shape, amp: f64, cad: f64, activity: u16, d: &mut Draws) {
        for _ in 0..n {
            let cadence = shape.cadence * cad * self.user.cadence * d.jitter(STRIDE_CADENCE_JITTER);
            let stride_amp = amp * self.user.amplitude * d.jitter(STRIDE_AMPLITUDE_JITTER);
            let mut legs = [[0.0; 5]; 2];
            for (leg, coeffs) in legs.iter_mut().enumerate() {
                let scale = stride_amp * self.user.leg_scale(leg);
                let mut a1 = shape.a1 * scale;
                let mut a2 = shape.a2 * scale;
                let mut mean = shape.mean + self.user.offset_deg;
                if self.exo {
                    // More swing flexion, stance extension unchanged: grow the amplitude and
                    // lift the mean by the first harmonic's growth.
                    mean += self.user.exo_gain * a1;
                    a1 *= 1.0 + self.user.exo_gain;
                    a2 *= 1.0 + self.user.exo_gain;
                }
                *coeffs = harmonic(mean, a1, shape.p1, a2, shape.p2);
            }
            self.plan.strides.push(Stride {
                activity,
                cadence,
                legs,
            });
        }
    }

    fn landing(&mut self, d: &mut Draws) {
        let n = d.rng.random_range(1..=2);
        self.walk(
            n,
            mode_shape(Class::LG),
            LANDING_AMPLITUDE,
            LANDING_CADENCE,
            ACT_LANDING,
            d,
        );
    }

    fn standing(&mut self, d: &mut Draws) {
        self.plan
            .sections
            .push((self.plan.strides.len(), Label::Excluded));
        let seconds = d.uniform(STANDING_SECONDS.0, STANDING_SECONDS.1);
        // The phase keeps running while standing (amplitude zero) so that the timeline stays
        // one phase; its rate only sets the duration.
        let cadence = STANDING_STRIDES as f64 / seconds;
        let mut legs = [[0.0; 5]; 2];
        for coeffs in &mut legs {
            coeffs[0] =
                self.user.offset_deg + d.uniform(STANDING_POSTURE_DEG.0, STANDING_POSTURE_DEG.1);
        }
        for _ in 0..STANDING_STRIDES {
            self.plan.strides.push(Stride {
                activity: ACT_STANDING,
                cadence,
                legs,
            });
        }
    }
}

fn harmonic(mean: f64, a1: f64, p1: f64, a2: f64, p2: f64) -> Coeffs {
    let (s1, c1) = (TAU * p1).sin_cos();
    let (s2, c2) = (2.0 * TAU * p2).sin_cos();
    [mean, a1 * c1, a1 * s1, a2 * c2, a2 * s2]
}

fn build_plan(user: &UserParams, route: usize, exo: bool, d: &mut Draws) -> Plan {
    let mut b = PlanBuilder {
        user,
        exo,
        plan: Plan {
            strides: Vec::new(),
            sections: Vec::new(),
        },
    };
    b.standing(d);
    let mut previous_was_stairs = false;
    for section in route_sections(route) {
        match section {
            Section::Stairs { class, ramps } => {
                // Two staircases in a row: the turn between them belongs to the first (the
                // participant is still on the staircase; the switch changes on the new ramp).
                if previous_was_stairs {
                    b.landing(d);
                }
                b.plan
                    .sections
                    .push((b.plan.strides.len(), Label::Class(class)));
                let activity = if class == Class::SA {
                    ACT_STAIR_ASCENT
                } else {
                    ACT_STAIR_DESCENT
                };
                for ramp in 0..ramps {
                    if ramp > 0 {
                        b.landing(d);
                    }
                    b.walk(STRIDES_PER_RAMP, mode_shape(class), 1.0, 1.0, activity, d);
                }
                previous_was_stairs = true;
            }
            Section::Level { metres } => {
                b.plan
                    .sections
                    .push((b.plan.strides.len(), Label::Class(Class::LG)));
                let n = (metres / user.stride_length_m).round().max(1.0) as usize;
                b.walk(n, mode_shape(Class::LG), 1.0, 1.0, ACT_LEVEL, d);
                previous_was_stairs = false;
            }
        }
    }
    b.standing(d);
    b.plan
}

/// Where phase `x` falls between stride centres: the two strides, the smoothstep weight of the
/// second and its derivative with respect to `x`. Outside the first and last centres the end
/// stride holds.
fn knots(n: usize, x: f64) -> (usize, usize, f64, f64) {
    let y = x - 0.5;
    if y <= 0.0 || n < 2 {
        return (0, 0, 0.0, 0.0);
    }
    let last = (n - 1) as f64;
    if y >= last {
        return (n - 1, n - 1, 0.0, 0.0);
    }
    let k = y.floor();
    let u = y - k;
    let k = k as usize;
    (k, k + 1, u * u * (3.0 - 2.0 * u), 6.0 * u * (1.0 - u))
}

fn cadence_at(strides: &[Stride], x: f64) -> f64 {
    let (a, b, w, _) = knots(strides.len(), x);
    strides[a].cadence + w * (strides[b].cadence - strides[a].cadence)
}

/// One leg's angle and its derivative with respect to phase, at phase `x`.
fn angle_at(strides: &[Stride], leg: usize, x: f64) -> (f64, f64) {
    let (a, b, w, dw) = knots(strides.len(), x);
    let (pa, pb) = (&strides[a].legs[leg], &strides[b].legs[leg]);
    let (s1, c1) = (TAU * x).sin_cos();
    let (s2, c2) = (2.0 * TAU * x).sin_cos();
    let basis = [1.0, c1, s1, c2, s2];
    let dbasis = [0.0, -TAU * s1, TAU * c1, -2.0 * TAU * s2, 2.0 * TAU * c2];
    let mut theta = 0.0;
    let mut dtheta = 0.0;
    for j in 0..5 {
        let p = pa[j] + w * (pb[j] - pa[j]);
        let dp = dw * (pb[j] - pa[j]);
        theta += p * basis[j];
        dtheta += p * dbasis[j] + dp * basis[j];
    }
    (theta, dtheta)
}

/// The drift of one angle: an OU bias rate integrated with a leak.
#[derive(Debug, Clone, Copy)]
struct Drift {
    rate: f64,
    offset: f64,
}

impl Drift {
    fn new(d: &mut Draws) -> Self {
        // The bias rate starts from its stationary distribution; the offset from zero, since
        // the filter is aligned when the recording starts.
        Self {
            rate: BIAS_RATE_SD_DEG_S * d.normal(),
            offset: 0.0,
        }
    }

    /// Rate of change of the offset now: what the gyro adds to the true angular velocity.
    fn slope(&self) -> f64 {
        self.rate - self.offset / DRIFT_LEAK_TAU_S
    }

    fn step(&mut self, dt: f64, d: &mut Draws) {
        // Euler with the slope reported at this sample, so the velocity column is exactly the
        // discrete derivative of the drift it sees.
        self.offset += self.slope() * dt;
        self.rate += -self.rate / BIAS_RATE_TAU_S * dt
            + BIAS_RATE_SD_DEG_S * (2.0 * dt / BIAS_RATE_TAU_S).sqrt() * d.normal();
    }
}

fn generate_sequence(
    user_id: &UserId,
    user: &UserParams,
    route: usize,
    exo: bool,
    rate_hz: f64,
    d: &mut Draws,
) -> Result<Generated, String> {
    let plan = build_plan(user, route, exo, d);
    let strides = &plan.strides;
    let n_strides = strides.len();
    let end = n_strides as f64;
    let dt = 1.0 / rate_hz;

    // Rough size, for one allocation: the slowest cadence bounds the duration.
    let min_cadence = strides
        .iter()
        .map(|s| s.cadence)
        .fold(f64::INFINITY, f64::min);
    if !(min_cadence.is_finite() && min_cadence > 0.0) {
        return Err(format!("route {route}: the plan has no positive cadence"));
    }
    let capacity = ((end / min_cadence) * rate_hz).ceil() as usize + 2;

    let mut columns: Vec<Vec<f32>> = (0..4).map(|_| Vec::with_capacity(capacity)).collect();
    let mut activity = Vec::with_capacity(capacity);
    let mut stride_starts_s = Vec::with_capacity(n_strides + 1);
    stride_starts_s.push(0.0);
    let mut drift = [Drift::new(d), Drift::new(d)];

    let mut phi = 0.0_f64;
    let mut i = 0usize;
    while phi < end {
        let f = cadence_at(strides, phi);
        for leg in 0..2 {
            let (theta, dtheta_dx) = angle_at(strides, leg, phi + 0.5 * leg as f64);
            let angle = theta + drift[leg].offset + ANGLE_NOISE_DEG * d.normal();
            let velocity = dtheta_dx * f + drift[leg].slope() + VELOCITY_NOISE_DEG_S * d.normal();
            columns[leg].push(angle as f32);
            columns[2 + leg].push(velocity as f32);
        }
        activity.push(strides[(phi as usize).min(n_strides - 1)].activity);
        for leg_drift in &mut drift {
            leg_drift.step(dt, d);
        }

        // Midpoint step of dφ/dt = f(φ).
        let next = phi + dt * cadence_at(strides, phi + 0.5 * dt * f);
        let mut k = phi.floor() + 1.0;
        while k <= next && k <= end {
            stride_starts_s.push((i as f64 + (k - phi) / (next - phi)) * dt);
            k += 1.0;
        }
        phi = next;
        i += 1;
    }
    let n = activity.len();

    // The switch: each press lags its true transition by a human delay, except the trims at
    // walk onset and walk end, which are exact.
    let mut transitions = Vec::with_capacity(plan.sections.len().saturating_sub(1));
    let mut last_press = 0.0_f64;
    for pair in plan.sections.windows(2) {
        let (_, from) = pair[0];
        let (start, to) = pair[1];
        let time_s = stride_starts_s
            .get(start)
            .copied()
            .ok_or_else(|| format!("route {route}: section start {start} was never reached"))?;
        let delay = if from == Label::Excluded || to == Label::Excluded {
            0.0
        } else {
            d.uniform(SWITCH_DELAY_S.0, SWITCH_DELAY_S.1)
        };
        // Presses come in route order even if a delay were longer than a section.
        let press_s = (time_s + delay).max(last_press);
        last_press = press_s;
        transitions.push(TrueTransition {
            time_s,
            press_s,
            from,
            to,
        });
    }
    let mut labels = Vec::with_capacity(n);
    let mut current = plan.sections.first().map_or(Label::Excluded, |s| s.1);
    let mut next_press = 0;
    for s in 0..n {
        let t = s as f64 * dt;
        while next_press < transitions.len() && transitions[next_press].press_s <= t {
            current = transitions[next_press].to;
            next_press += 1;
        }
        labels.push(current);
    }

    let condition = if exo { "exo-on" } else { "exo-off" };
    let sequence = Sequence {
        id: format!("{user_id}-r{route}-{condition}"),
        user: user_id.clone(),
        condition: condition.to_string(),
        rate_hz,
        feature_names: thigh_features().into_iter().map(|f| f.name).collect(),
        columns,
        labels,
        activity,
    };
    sequence.check_shape()?;
    Ok(Generated {
        sequence,
        truth: Truth {
            route,
            stride_starts_s,
            stride_activity: strides.iter().map(|s| s.activity).collect(),
            transitions,
        },
    })
}

/// Generates the protocol and writes it as the dataset `name` under `dir` (sequence files, then
/// the manifest, marked synthetic, with the generator's settings).
pub fn write(
    dir: &std::path::Path,
    name: &str,
    cfg: &SynthConfig,
) -> Result<crate::Manifest, crate::DataError> {
    use crate::manifest::{MANIFEST_FORMAT, Manifest, Source};
    let seqs = generate(cfg).map_err(crate::DataError::Config)?;
    let settings = [
        ("users", cfg.users.to_string()),
        ("seed", cfg.seed.to_string()),
        ("rate_hz", cfg.rate_hz.to_string()),
        (
            "generator",
            format!("gaitcast-data {}", env!("CARGO_PKG_VERSION")),
        ),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    let manifest = Manifest {
        format: MANIFEST_FORMAT,
        name: name.to_string(),
        description: "Synthetic paper protocol (Sec. IV-D): three routes x exosuit on/off per user"
            .to_string(),
        source: Source {
            kind: "synthetic".to_string(),
            path: None,
            citation: None,
            settings,
            synthetic: true,
        },
        rate_hz: cfg.rate_hz,
        features: crate::schema::thigh_features(),
        classes: crate::Class::ALL
            .iter()
            .map(|c| c.name().to_string())
            .collect(),
        label_rule: "route sections from a label switch pressed with a human delay; standing at \
                     start and end kept, labelled excluded"
            .to_string(),
        activity_codes: activity_names()
            .into_iter()
            .map(|(k, v)| (k, v.to_string()))
            .collect(),
        sequences: Vec::new(),
        rejected: Vec::new(),
        fingerprint: String::new(),
    };
    crate::store::write_dataset(dir, manifest, &seqs)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeSet;

    fn cfg(users: usize, seed: u64) -> SynthConfig {
        SynthConfig {
            users,
            seed,
            rate_hz: 30.0,
        }
    }

    fn gen_truth(users: usize, seed: u64) -> Vec<Generated> {
        generate_with_truth(&cfg(users, seed)).expect("valid config")
    }

    /// Sample indices with time in [t0, t1).
    fn span(seq: &Sequence, t0: f64, t1: f64) -> std::ops::Range<usize> {
        let a = (t0 * seq.rate_hz).ceil().max(0.0) as usize;
        let b = ((t1 * seq.rate_hz).ceil().max(0.0) as usize).min(seq.len());
        a.min(b)..b
    }

    fn percentile(values: &[f32], q: f64) -> f64 {
        let mut v: Vec<f32> = values.to_vec();
        v.sort_by(f32::total_cmp);
        let idx = ((v.len() - 1) as f64 * q).round() as usize;
        f64::from(v[idx])
    }

    /// Strides whose neighbours have the same activity: free of transition blending.
    fn interior_strides(truth: &Truth, code: u16) -> Vec<usize> {
        let a = &truth.stride_activity;
        (1..a.len().saturating_sub(1))
            .filter(|&k| a[k] == code && a[k - 1] == code && a[k + 1] == code)
            .collect()
    }

    fn mean_stride_range(g: &Generated, code: u16, leg: usize) -> f64 {
        let ks = interior_strides(&g.truth, code);
        assert!(
            !ks.is_empty(),
            "{}: no interior strides of {code}",
            g.sequence.id
        );
        let col = &g.sequence.columns[leg];
        let ranges: Vec<f64> = ks
            .iter()
            .map(|&k| {
                let r = span(
                    &g.sequence,
                    g.truth.stride_starts_s[k],
                    g.truth.stride_starts_s[k + 1],
                );
                percentile(&col[r.clone()], 0.95) - percentile(&col[r], 0.05)
            })
            .collect();
        ranges.iter().sum::<f64>() / ranges.len() as f64
    }

    fn correlation(a: &[f64], b: &[f64]) -> f64 {
        let n = a.len() as f64;
        let ma = a.iter().sum::<f64>() / n;
        let mb = b.iter().sum::<f64>() / n;
        let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
        for (x, y) in a.iter().zip(b) {
            sab += (x - ma) * (y - mb);
            saa += (x - ma) * (x - ma);
            sbb += (y - mb) * (y - mb);
        }
        sab / (saa * sbb).sqrt()
    }

    fn moving_average(x: &[f64], half: usize) -> Vec<f64> {
        (0..x.len())
            .map(|i| {
                let a = i.saturating_sub(half);
                let b = (i + half + 1).min(x.len());
                x[a..b].iter().sum::<f64>() / (b - a) as f64
            })
            .collect()
    }

    #[test]
    fn same_seed_same_output_different_seed_differs() {
        let a = generate(&cfg(2, 7)).expect("generate");
        let b = generate(&cfg(2, 7)).expect("generate");
        let c = generate(&cfg(2, 8)).expect("generate");
        assert_eq!(a, b);
        assert_ne!(a, c);
        // Not just a reorder: the signals themselves differ.
        let find = |v: &[Sequence], id: &str| {
            v.iter()
                .find(|s| s.id == id)
                .map(|s| s.columns[0].clone())
                .expect("sequence present")
        };
        assert_ne!(find(&a, "u01-r1-exo-off"), find(&c, "u01-r1-exo-off"));
    }

    #[test]
    fn earlier_users_do_not_depend_on_the_user_count() {
        let two = generate(&cfg(2, 3)).expect("generate");
        let three = generate(&cfg(3, 3)).expect("generate");
        assert_eq!(two.len(), 12);
        assert_eq!(three.len(), 18);
        assert_eq!(two[..], three[..12]);
    }

    #[test]
    fn rejects_bad_configs() {
        for bad in [
            SynthConfig {
                users: 0,
                ..SynthConfig::default()
            },
            SynthConfig {
                rate_hz: 0.0,
                ..SynthConfig::default()
            },
            SynthConfig {
                rate_hz: -30.0,
                ..SynthConfig::default()
            },
            SynthConfig {
                rate_hz: f64::NAN,
                ..SynthConfig::default()
            },
            SynthConfig {
                rate_hz: f64::INFINITY,
                ..SynthConfig::default()
            },
            SynthConfig {
                rate_hz: 30_000.0,
                ..SynthConfig::default()
            },
        ] {
            assert!(generate(&bad).is_err(), "{bad:?} accepted");
        }
        assert_eq!(SynthConfig::default().rate_hz, 30.0);
        assert!(SynthConfig::default().validate().is_ok());
    }

    #[test]
    fn six_sequences_per_user_with_ids_and_conditions() {
        let seqs = generate(&cfg(3, 11)).expect("generate");
        assert_eq!(seqs.len(), 18);
        let mut orders = BTreeSet::new();
        for (u, chunk) in seqs.chunks(6).enumerate() {
            let user = format!("u{:02}", u + 1);
            let ids: BTreeSet<String> = chunk.iter().map(|s| s.id.clone()).collect();
            let expected: BTreeSet<String> = (1..=3)
                .flat_map(|r| ["on", "off"].map(|c| format!("{user}-r{r}-exo-{c}")))
                .collect();
            assert_eq!(ids, expected);
            for s in chunk {
                assert_eq!(s.user.as_str(), user);
                assert!(s.id.ends_with(&s.condition), "{} vs {}", s.id, s.condition);
                assert!(s.condition == "exo-on" || s.condition == "exo-off");
            }
            orders.insert(
                chunk
                    .iter()
                    .map(|s| s.id[4..].to_string())
                    .collect::<Vec<_>>(),
            );
        }
        // The walking order is randomised per user.
        assert!(orders.len() > 1, "all users walked in the same order");
    }

    #[test]
    fn shapes_and_features() {
        let names: Vec<String> = thigh_features().into_iter().map(|f| f.name).collect();
        assert_eq!(names.len(), 4);
        for s in generate(&cfg(1, 1)).expect("generate") {
            s.check_shape().expect("shape");
            assert_eq!(s.feature_names, names);
            assert_eq!(s.rate_hz, 30.0);
            assert!(s.columns.iter().flatten().all(|v| v.is_finite()));
            let known: BTreeSet<u16> = ROUTE_CODES.iter().map(|c| c.0).collect();
            assert!(s.activity.iter().all(|a| known.contains(a)));
        }
        assert_eq!(activity_names().len(), 5);
    }

    #[test]
    fn rate_sets_sample_count() {
        let at = |rate_hz| {
            generate(&SynthConfig {
                users: 1,
                seed: 5,
                rate_hz,
            })
            .expect("generate")
        };
        let (a, b) = (at(30.0), at(100.0));
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(x.id, y.id);
            // Same seed, same plan: the durations agree within a sample or two.
            assert!((x.duration_s() - y.duration_s()).abs() < 0.1, "{}", x.id);
            assert_eq!(y.rate_hz, 100.0);
        }
    }

    #[test]
    fn every_sequence_has_all_classes_and_excluded_only_at_the_ends() {
        for g in gen_truth(2, 21) {
            let s = &g.sequence;
            let (counts, excluded) = s.class_counts();
            assert!(counts.iter().all(|&c| c > 0), "{}: {counts:?}", s.id);
            assert!(excluded > 0);
            let head = s
                .labels
                .iter()
                .take_while(|l| **l == Label::Excluded)
                .count();
            let tail = s
                .labels
                .iter()
                .rev()
                .take_while(|l| **l == Label::Excluded)
                .count();
            assert_eq!(head + tail, excluded, "{}: Excluded inside the walk", s.id);
            for (secs, what) in [(head, "start"), (tail, "end")] {
                let secs = secs as f64 / s.rate_hz;
                assert!((2.9..=5.2).contains(&secs), "{} {what}: {secs} s", s.id);
            }
            for (l, a) in s.labels.iter().zip(&s.activity) {
                assert_eq!(*l == Label::Excluded, *a == ACT_STANDING, "{}", s.id);
            }
        }
    }

    #[test]
    fn routes_follow_the_protocol() {
        for g in gen_truth(2, 4) {
            let count = |code| {
                g.truth
                    .stride_activity
                    .iter()
                    .filter(|&&a| a == code)
                    .count()
            };
            // Every route climbs and descends ten ramps in all (route 3: 2 + 8 of each).
            assert_eq!(
                count(ACT_STAIR_ASCENT),
                10 * STRIDES_PER_RAMP,
                "{}",
                g.sequence.id
            );
            assert_eq!(count(ACT_STAIR_DESCENT), 10 * STRIDES_PER_RAMP);
            let metres = match g.truth.route {
                1 | 3 => 140.0,
                _ => 40.0,
            };
            let level = count(ACT_LEVEL) as f64;
            let nominal = metres / STRIDE_LENGTH_M;
            assert!(
                (level - nominal).abs() <= nominal * 0.06 + 1.0,
                "{}: {level} level strides",
                g.sequence.id
            );
            // Ramps are separated by landings: count the ramp runs in the sample activity.
            let runs = |code| {
                let a = &g.sequence.activity;
                (0..a.len())
                    .filter(|&i| a[i] == code && (i == 0 || a[i - 1] != code))
                    .count()
            };
            assert_eq!(runs(ACT_STAIR_ASCENT), 10);
            assert_eq!(runs(ACT_STAIR_DESCENT), 10);
            let landings = runs(ACT_LANDING);
            // Between the ramps of each staircase, plus the turn between route 3's two short
            // staircases: 7 + 1 + 1 + 1 + 7; routes 1 and 2: 9 + 9.
            let expected = if g.truth.route == 3 { 17 } else { 18 };
            assert_eq!(landings, expected, "{}", g.sequence.id);
            // Minutes of data, not seconds or hours.
            let d = g.sequence.duration_s();
            assert!((100.0..400.0).contains(&d), "{}: {d} s", g.sequence.id);
        }
    }

    #[test]
    fn stride_range_orders_sa_over_lg_over_sd() {
        for g in gen_truth(3, 9) {
            for leg in 0..2 {
                let sa = mean_stride_range(&g, ACT_STAIR_ASCENT, leg);
                let lg = mean_stride_range(&g, ACT_LEVEL, leg);
                let sd = mean_stride_range(&g, ACT_STAIR_DESCENT, leg);
                assert!(
                    sa > lg * 1.15 && lg > sd * 1.15,
                    "{}: {sa} {lg} {sd}",
                    g.sequence.id
                );
                // And near the designed ranges, allowing for the user's ±15 % and the exosuit.
                assert!((42.0..75.0).contains(&sa), "{}: SA {sa}", g.sequence.id);
                assert!((30.0..52.0).contains(&lg), "{}: LG {lg}", g.sequence.id);
                assert!((20.0..40.0).contains(&sd), "{}: SD {sd}", g.sequence.id);
            }
        }
    }

    /// Strides per second from hysteresis zero crossings of the mean-removed angle over the
    /// interior strides of `code` (each maximal run of them taken separately).
    fn crossing_cadence(g: &Generated, code: u16) -> f64 {
        let ks = interior_strides(&g.truth, code);
        let mut runs: Vec<(usize, usize)> = Vec::new();
        for k in ks {
            match runs.last_mut() {
                Some(r) if r.1 == k => r.1 = k + 1,
                _ => runs.push((k, k + 1)),
            }
        }
        let (mut crossings, mut seconds) = (0usize, 0.0);
        for (k0, k1) in runs {
            let t0 = g.truth.stride_starts_s[k0];
            let t1 = g.truth.stride_starts_s[k1];
            let r = span(&g.sequence, t0, t1);
            let x: Vec<f64> = g.sequence.columns[0][r]
                .iter()
                .map(|&v| f64::from(v))
                .collect();
            let mean = x.iter().sum::<f64>() / x.len() as f64;
            let mut state = 0i8;
            for v in x {
                let s = if v - mean > 3.0 {
                    1
                } else if v - mean < -3.0 {
                    -1
                } else {
                    0
                };
                if s != 0 && s != state {
                    if state != 0 {
                        crossings += 1;
                    }
                    state = s;
                }
            }
            seconds += t1 - t0;
        }
        crossings as f64 / 2.0 / seconds
    }

    #[test]
    fn cadence_differs_between_sa_and_lg() {
        for g in gen_truth(2, 13) {
            let sa = crossing_cadence(&g, ACT_STAIR_ASCENT);
            let lg = crossing_cadence(&g, ACT_LEVEL);
            assert!(lg > sa * 1.12, "{}: LG {lg} SA {sa}", g.sequence.id);
            assert!((0.65..1.2).contains(&lg), "{}: LG {lg}", g.sequence.id);
        }
    }

    #[test]
    fn velocity_is_the_derivative_of_the_angle() {
        for g in gen_truth(1, 17) {
            let s = &g.sequence;
            for leg in 0..2 {
                let angle: Vec<f64> = s.columns[leg].iter().map(|&v| f64::from(v)).collect();
                let vel: Vec<f64> = s.columns[2 + leg].iter().map(|&v| f64::from(v)).collect();
                let angle = moving_average(&angle, 2);
                let vel = moving_average(&vel, 2);
                let n = angle.len();
                let diff: Vec<f64> = (1..n - 1)
                    .map(|i| (angle[i + 1] - angle[i - 1]) * s.rate_hz / 2.0)
                    .collect();
                let v = &vel[1..n - 1];
                let r = correlation(&diff, v);
                assert!(r > 0.9, "{} leg {leg}: r = {r}", s.id);
                // Same scale, not merely proportional: least-squares slope near 1.
                let slope = diff.iter().zip(v).map(|(a, b)| a * b).sum::<f64>()
                    / v.iter().map(|b| b * b).sum::<f64>();
                assert!(
                    (0.85..1.1).contains(&slope),
                    "{} leg {leg}: slope {slope}",
                    s.id
                );
            }
        }
    }

    #[test]
    fn label_switch_lags_the_true_transition() {
        let mut entered_sa_from_walking = 0;
        for g in gen_truth(2, 23) {
            let s = &g.sequence;
            let dt = 1.0 / s.rate_hz;
            for tr in &g.truth.transitions {
                let first = s
                    .labels
                    .iter()
                    .enumerate()
                    .position(|(i, l)| *l == tr.to && i as f64 * dt >= tr.time_s - 1.0)
                    .expect("new label appears") as f64
                    * dt;
                if tr.from == Label::Excluded || tr.to == Label::Excluded {
                    assert!((first - tr.time_s).abs() <= dt + 1e-9, "{}: {tr:?}", s.id);
                } else {
                    let lag = first - tr.time_s;
                    assert!(
                        (SWITCH_DELAY_S.0 - 1e-9..=SWITCH_DELAY_S.1 + dt).contains(&lag),
                        "{}: lag {lag} for {tr:?}",
                        s.id
                    );
                }
            }
            // Entering a staircase from walking, the first SA label comes after the first
            // ascent stride starts: that stride's first samples are already stair kinematics
            // under the previous label. (Route 1 starts on the stairs, where the label begins
            // with the walk; that case is the exact trim checked above.)
            for tr in g
                .truth
                .transitions
                .iter()
                .filter(|tr| tr.to == Label::Class(Class::SA) && tr.from != Label::Excluded)
            {
                entered_sa_from_walking += 1;
                let i = (tr.time_s * s.rate_hz).ceil() as usize;
                assert_eq!(s.activity[i], ACT_STAIR_ASCENT, "{}", s.id);
                assert_eq!(s.labels[i], tr.from, "{}", s.id);
                let first_sa = (i..s.len())
                    .find(|&j| s.labels[j] == Label::Class(Class::SA))
                    .expect("SA label") as f64
                    * dt;
                assert!(first_sa >= tr.time_s + SWITCH_DELAY_S.0 - 1e-9, "{}", s.id);
            }
        }
        // Routes 2 and 3 enter the stairs upwards from level ground.
        assert!(entered_sa_from_walking >= 6, "{entered_sa_from_walking}");
    }

    #[test]
    fn legs_are_anti_phase_on_level_ground() {
        for g in gen_truth(2, 29) {
            let s = &g.sequence;
            // The first level section only (route 3 has two, with stairs between).
            let ks = interior_strides(&g.truth, ACT_LEVEL);
            let k0 = ks[0];
            let k1 = ks
                .windows(2)
                .find(|w| w[1] != w[0] + 1)
                .map_or(ks[ks.len() - 1], |w| w[0])
                + 1;
            let r = span(s, g.truth.stride_starts_s[k0], g.truth.stride_starts_s[k1]);
            let left: Vec<f64> = s.columns[0][r.clone()]
                .iter()
                .map(|&v| f64::from(v))
                .collect();
            let right: Vec<f64> = s.columns[1][r].iter().map(|&v| f64::from(v)).collect();
            let c = correlation(&left, &right);
            assert!(c < -0.7, "{}: correlation {c}", s.id);
        }
    }

    #[test]
    fn exosuit_enlarges_the_stride_range() {
        let gens = gen_truth(3, 31);
        for u in 0..3 {
            let user = format!("u{:02}", u + 1);
            let range = |exo: &str| {
                let g = gens
                    .iter()
                    .find(|g| g.sequence.id == format!("{user}-r1-exo-{exo}"))
                    .expect("sequence");
                (mean_stride_range(g, ACT_LEVEL, 0) + mean_stride_range(g, ACT_LEVEL, 1)) / 2.0
            };
            let ratio = range("on") / range("off");
            assert!((1.015..1.08).contains(&ratio), "{user}: ratio {ratio}");
        }
    }

    #[test]
    fn standing_shows_only_sensor_noise() {
        for g in gen_truth(1, 37) {
            let s = &g.sequence;
            // Over the first standing second the leg is still: sample-to-sample changes are
            // the white noise (σ√2) and a negligible drift.
            let n = s.rate_hz as usize;
            let col = &s.columns[0][..n];
            let d: Vec<f64> = col.windows(2).map(|w| f64::from(w[1] - w[0])).collect();
            let sd = (d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64).sqrt() / 2f64.sqrt();
            assert!((0.3..0.75).contains(&sd), "{}: angle noise {sd}", s.id);
            let v = &s.columns[2][..n];
            let vsd = (v.iter().map(|x| f64::from(*x).powi(2)).sum::<f64>() / n as f64).sqrt();
            assert!((3.0..7.5).contains(&vsd), "{}: velocity noise {vsd}", s.id);
        }
    }
}
