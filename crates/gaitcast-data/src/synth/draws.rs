//! The generator's random source.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::TAU;

/// The random source of one user or sequence: a ChaCha stream and Box–Muller normals (the second
/// value of each pair is kept for the next call).
#[derive(Debug, Clone)]
pub(super) struct Draws {
    pub(super) rng: ChaCha8Rng,
    spare: Option<f64>,
}

impl Draws {
    pub(super) fn new(rng: ChaCha8Rng) -> Self {
        Self { rng, spare: None }
    }

    /// A child source for one sequence, so its draws do not depend on how many its siblings
    /// made.
    pub(super) fn child(&mut self) -> Self {
        Self::new(ChaCha8Rng::seed_from_u64(self.rng.random::<u64>()))
    }

    /// Uniform in [lo, hi].
    pub(super) fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.rng.random_range(lo..=hi)
    }

    /// Uniform in ±`half`.
    pub(super) fn spread(&mut self, half: f64) -> f64 {
        self.uniform(-half, half)
    }

    /// Standard normal.
    pub(super) fn normal(&mut self) -> f64 {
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
    pub(super) fn jitter(&mut self, sigma: f64) -> f64 {
        1.0 + sigma * self.normal().clamp(-3.0, 3.0)
    }
}
