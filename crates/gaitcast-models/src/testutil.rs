//! Small seeded fixtures for the unit tests: toy sequences whose class is visible in the
//! signal's amplitude and frequency, and untrained models around random networks.

use burn::prelude::*;
use gaitcast_data::{Class, Label, Sequence, UserId};
use rand::{Rng, SeedableRng};

use crate::init::ModelRng;
use crate::model::{Architecture, ModelMeta, TrainedModel};
use crate::norm::Normalization;

pub(crate) fn features() -> Vec<String> {
    vec![
        "left_thigh_angle".to_string(),
        "right_thigh_angle".to_string(),
    ]
}

/// A sequence of `len` samples at 30 Hz: segments of 40–120 samples of one class each; the
/// angles oscillate with a class-dependent amplitude, mean and cadence, plus noise. The first
/// five samples are excluded (standing).
pub(crate) fn toy_sequence(id: &str, user: &str, len: usize, seed: u64) -> Sequence {
    let mut rng = ModelRng::seed_from_u64(seed);
    let mut labels = Vec::with_capacity(len);
    while labels.len() < len {
        let class = Class::ALL[rng.random_range(0..3)];
        let seg = rng.random_range(40..120);
        labels.extend(std::iter::repeat_n(Label::Class(class), seg));
    }
    labels.truncate(len);
    for l in labels.iter_mut().take(5) {
        *l = Label::Excluded;
    }
    let mut phase = 0.0f32;
    let mut left = Vec::with_capacity(len);
    let mut right = Vec::with_capacity(len);
    for l in &labels {
        let (amp, mean, cadence) = match l.class() {
            Some(Class::SA) => (30.0, 35.0, 0.8),
            Some(Class::LG) => (22.0, 10.0, 1.0),
            Some(Class::SD) => (15.0, 5.0, 1.2),
            None => (0.0, 0.0, 0.0),
        };
        phase += cadence / 30.0 * std::f32::consts::TAU;
        left.push(mean + amp * phase.sin() + rng.random_range(-1.0..1.0));
        right.push(mean + amp * (phase + std::f32::consts::PI).sin() + rng.random_range(-1.0..1.0));
    }
    Sequence {
        id: id.to_string(),
        user: UserId::new(user).expect("valid user id"),
        condition: "toy".to_string(),
        rate_hz: 30.0,
        feature_names: features(),
        columns: vec![left, right],
        labels,
        activity: vec![0; len],
    }
}

/// An untrained model around a freshly initialised network, with a non-trivial normalisation.
pub(crate) fn untrained(arch: Architecture, seed: u64) -> TrainedModel {
    let device = Device::flex();
    let network = arch
        .init(&device, &mut ModelRng::seed_from_u64(seed))
        .expect("valid architecture");
    let n = arch.n_features();
    let normalization = Normalization {
        mean: (0..n).map(|i| 10.0 + i as f32).collect(),
        std: (0..n).map(|i| 15.0 + 2.0 * i as f32).collect(),
    };
    let meta = ModelMeta {
        architecture: arch,
        features: features().into_iter().take(n).collect(),
        classes: Class::ALL.to_vec(),
        rate_hz: 30.0,
        normalization,
        training: None,
    };
    TrainedModel::new(meta, network, device).expect("consistent model")
}

/// `n` values drawn uniformly from [-1, 1).
pub(crate) fn random(n: usize, rng: &mut ModelRng) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-1.0f32..1.0)).collect()
}

/// The largest absolute elementwise difference of two equally long slices.
pub(crate) fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}
