//! The sensor model: white noise on both columns, and the slow drift an orientation filter
//! leaves of a gyroscope bias.

use super::draws::Draws;

/// Sensor model.
pub(super) const ANGLE_NOISE_DEG: f64 = 0.5;
pub(super) const VELOCITY_NOISE_DEG_S: f64 = 5.0;
const BIAS_RATE_SD_DEG_S: f64 = 0.05;
const BIAS_RATE_TAU_S: f64 = 30.0;
const DRIFT_LEAK_TAU_S: f64 = 120.0;

/// The drift of one angle: an OU bias rate integrated with a leak.
#[derive(Debug, Clone, Copy)]
pub(super) struct Drift {
    rate: f64,
    pub(super) offset: f64,
}

impl Drift {
    pub(super) fn new(d: &mut Draws) -> Self {
        // The bias rate starts from its stationary distribution; the offset from zero, since
        // the filter is aligned when the recording starts.
        Self {
            rate: BIAS_RATE_SD_DEG_S * d.normal(),
            offset: 0.0,
        }
    }

    /// Rate of change of the offset now: what the gyro adds to the true angular velocity.
    pub(super) fn slope(&self) -> f64 {
        self.rate - self.offset / DRIFT_LEAK_TAU_S
    }

    pub(super) fn step(&mut self, dt: f64, d: &mut Draws) {
        // Euler with the slope reported at this sample, so the velocity column is exactly the
        // discrete derivative of the drift it sees.
        self.offset += self.slope() * dt;
        self.rate += -self.rate / BIAS_RATE_TAU_S * dt
            + BIAS_RATE_SD_DEG_S * (2.0 * dt / BIAS_RATE_TAU_S).sqrt() * d.normal();
    }
}
