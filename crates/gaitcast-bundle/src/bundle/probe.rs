//! The test input a bundle carries and the check a suit runs with it: a deterministic gait-like
//! input, the lab's batch outputs for it, and the suit's streaming pass that must agree within
//! [`TEST_TOLERANCE`].

use gaitcast_models::{TcnStreamer, TrainedModel};

use super::{Manifest, Rejection, TEST_TOLERANCE};
use crate::error::Result;

pub(super) fn run_test_input(model: &TrainedModel, m: &Manifest) -> Result<(), Rejection> {
    let fail = |e: String| Rejection::TestFailed(e);
    if m.test_input.is_empty() || m.expected_now.len() != m.test_input.len() {
        return Err(fail(format!(
            "{} test samples but {} expected outputs",
            m.test_input.len(),
            m.expected_now.len()
        )));
    }
    let mut stream = TcnStreamer::new(model).map_err(|e| fail(e.to_string()))?;
    let centre = stream.window_len() / 2;
    let c = m.classes.len();
    let mut last = Vec::new();
    let mut worst = 0f32;
    for (t, (sample, expected)) in m.test_input.iter().zip(&m.expected_now).enumerate() {
        let out = stream
            .push(sample)
            .map_err(|e| fail(format!("sample {t}: {e}")))?;
        let now = &out[centre * c..(centre + 1) * c];
        if expected.len() != c {
            return Err(fail(format!(
                "expected output {t} has {} classes",
                expected.len()
            )));
        }
        for (a, b) in now.iter().zip(expected) {
            worst = worst.max((a - b).abs());
        }
        last = out.to_vec();
    }
    if last.len() != m.expected_last.len() {
        return Err(fail("the last window has another length".into()));
    }
    for (a, b) in last.iter().zip(&m.expected_last) {
        worst = worst.max((a - b).abs());
    }
    if worst.is_nan() || worst > TEST_TOLERANCE {
        return Err(fail(format!(
            "outputs differ from the lab's by up to {worst:.3e} (tolerance {TEST_TOLERANCE:.0e})"
        )));
    }
    Ok(())
}

/// The lab side's reference outputs: the batch pass over the test input.
pub(super) fn batch_outputs(
    model: &TrainedModel,
    input: &[Vec<f32>],
) -> Result<(Vec<Vec<f32>>, Vec<f32>)> {
    let n_features = model.meta.features.len();
    let columns: Vec<Vec<f32>> = (0..n_features)
        .map(|f| input.iter().map(|s| s[f]).collect())
        .collect();
    let refs: Vec<&[f32]> = columns.iter().map(Vec::as_slice).collect();
    let probs = model.predict_columns(&refs)?;
    let c = model.meta.classes.len();
    let w = 2 * model.meta.architecture.target_half() + 1;
    let centre = w / 2;
    let now = (0..input.len())
        .map(|t| probs[(t * w + centre) * c..(t * w + centre + 1) * c].to_vec())
        .collect();
    let last = probs[(input.len() - 1) * w * c..].to_vec();
    Ok((now, last))
}

/// A deterministic gait-like test input: thigh angles swing at 1 Hz in antiphase, velocities
/// are their derivatives, other features are small sines.
pub fn test_input(features: &[String], rate_hz: f64, len: usize) -> Vec<Vec<f32>> {
    (0..len)
        .map(|t| {
            let time = t as f64 / rate_hz;
            features
                .iter()
                .map(|name| {
                    let phase = if name.starts_with("right") {
                        std::f64::consts::PI
                    } else {
                        0.0
                    };
                    let w = 2.0 * std::f64::consts::PI;
                    let value = if name.ends_with("angle") {
                        10.0 + 25.0 * (w * time + phase).sin()
                    } else if name.ends_with("velocity") {
                        25.0 * w * (w * time + phase).cos()
                    } else {
                        0.1 * (w * time + phase).sin()
                    };
                    value as f32
                })
                .collect()
        })
        .collect()
}
