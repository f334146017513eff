//! The kinematic model: each mode's gait-cycle shape, the per-user variation, and one leg's
//! angle at a phase, interpolated between the strides of a plan (see the module doc of
//! [`super`]).

use super::draws::Draws;
use super::protocol::Stride;
use crate::schema::Class;
use std::f64::consts::TAU;

/// One mode's gait-cycle shape, before per-user scaling.
#[derive(Debug, Clone, Copy)]
pub(super) struct Shape {
    /// Mean angle over the cycle, degrees.
    pub(super) mean: f64,
    /// First-harmonic amplitude (degrees) and the phase of its peak (cycles).
    pub(super) a1: f64,
    pub(super) p1: f64,
    /// Second-harmonic amplitude (degrees) and phase; it sets the timing asymmetry between
    /// stance and swing.
    pub(super) a2: f64,
    pub(super) p2: f64,
    /// Strides per second.
    pub(super) cadence: f64,
}

/// The shape of each walking mode (see the table in the module doc).
pub(super) fn mode_shape(class: Class) -> Shape {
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

/// Level stride length.
pub(super) const STRIDE_LENGTH_M: f64 = 1.4;

/// Per-user spreads (uniform, ±).
const USER_AMPLITUDE_SPREAD: f64 = 0.15;
const USER_CADENCE_SPREAD: f64 = 0.10;
const USER_OFFSET_SPREAD_DEG: f64 = 5.0;
const USER_ASYMMETRY_SPREAD: f64 = 0.04;
const USER_STRIDE_LENGTH_SPREAD: f64 = 0.05;
/// The exosuit's swing-flexion gain, uniform per user.
const EXO_GAIN: (f64, f64) = (0.03, 0.06);

/// Fixed per user.
#[derive(Debug, Clone, Copy)]
pub(super) struct UserParams {
    pub(super) amplitude: f64,
    pub(super) cadence: f64,
    pub(super) offset_deg: f64,
    /// Left amplitude × (1 + asymmetry), right × (1 − asymmetry).
    asymmetry: f64,
    pub(super) stride_length_m: f64,
    pub(super) exo_gain: f64,
}

impl UserParams {
    pub(super) fn draw(d: &mut Draws) -> Self {
        Self {
            amplitude: 1.0 + d.spread(USER_AMPLITUDE_SPREAD),
            cadence: 1.0 + d.spread(USER_CADENCE_SPREAD),
            offset_deg: d.spread(USER_OFFSET_SPREAD_DEG),
            asymmetry: d.spread(USER_ASYMMETRY_SPREAD),
            stride_length_m: STRIDE_LENGTH_M * (1.0 + d.spread(USER_STRIDE_LENGTH_SPREAD)),
            exo_gain: d.uniform(EXO_GAIN.0, EXO_GAIN.1),
        }
    }

    pub(super) fn leg_scale(&self, leg: usize) -> f64 {
        if leg == 0 {
            1.0 + self.asymmetry
        } else {
            1.0 - self.asymmetry
        }
    }
}

/// Harmonic coefficients of one leg's stride, `[m, c₁, s₁, c₂, s₂]` for
/// `θ = m + c₁ cos 2πx + s₁ sin 2πx + c₂ cos 4πx + s₂ sin 4πx`. Cartesian rather than
/// amplitude/phase so that interpolating two strides is linear and its derivative is simple.
pub(super) type Coeffs = [f64; 5];

pub(super) fn harmonic(mean: f64, a1: f64, p1: f64, a2: f64, p2: f64) -> Coeffs {
    let (s1, c1) = (TAU * p1).sin_cos();
    let (s2, c2) = (2.0 * TAU * p2).sin_cos();
    [mean, a1 * c1, a1 * s1, a2 * c2, a2 * s2]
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

pub(super) fn cadence_at(strides: &[Stride], x: f64) -> f64 {
    let (a, b, w, _) = knots(strides.len(), x);
    strides[a].cadence + w * (strides[b].cadence - strides[a].cadence)
}

/// One leg's angle and its derivative with respect to phase, at phase `x`.
pub(super) fn angle_at(strides: &[Stride], leg: usize, x: f64) -> (f64, f64) {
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
