//! The inference loop: the streaming pipeline over samples, the model swapped between two
//! samples when a new one is installed, each classified step published on the `modes` key.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use gaitcast_suit::pipeline::{Output, Pipeline, Sample};
use zenoh::Wait;

use super::{Installed, SuitNode};
use crate::error::{BridgeError, Result};
use crate::net::StepMessage;

/// How samples are paced.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Pace {
    /// As fast as the pipeline goes.
    Max,
    /// At the data rate times this factor (1.0: real time).
    RealTime(f64),
}

/// What a run of the inference loop did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunSummary {
    pub samples: u64,
    /// Samples that arrived while no model was installed (no assistance then).
    pub without_model: u64,
    pub steps: u64,
    /// Model swaps during the run.
    pub swaps: u64,
    /// Inside-the-runtime latency per sample (pipeline push), microseconds.
    pub latency_mean_us: f64,
    pub latency_p50_us: f64,
    pub latency_p99_us: f64,
    pub latency_max_us: f64,
    /// Step classes counted in [`gaitcast_data::Class::ALL`] order.
    pub step_classes: [u64; 3],
    pub wall_s: f64,
}

impl SuitNode {
    /// Runs the pipeline over `samples`, publishing each classified step on the modes key;
    /// `on_output` sees every output. Models installed meanwhile take over between samples.
    pub fn run(
        &self,
        samples: impl IntoIterator<Item = Sample>,
        pace: Pace,
        mut on_output: impl FnMut(&Output),
    ) -> Result<RunSummary> {
        let start = Instant::now();
        let rate = self.current().map_or(30.0, |i| i.manifest.rate_hz);
        let mut summary = RunSummary::default();
        let mut latencies = Vec::new();
        let mut active: Option<(u64, Pipeline, Arc<Installed>)> = None;
        for (k, sample) in samples.into_iter().enumerate() {
            if let Pace::RealTime(factor) = pace {
                let due = start + Duration::from_secs_f64(k as f64 / (rate * factor));
                if let Some(wait) = due.checked_duration_since(Instant::now()) {
                    std::thread::sleep(wait);
                }
            }
            let generation = self.shared.generation.load(Ordering::SeqCst);
            if active.as_ref().is_none_or(|(g, _, _)| *g != generation)
                && let Some(installed) = self.shared.current()
            {
                active = Some(match active.take() {
                    Some((_, mut pipeline, _)) => {
                        pipeline.swap_model(&installed.model)?;
                        summary.swaps += 1;
                        (generation, pipeline, installed)
                    }
                    None => (
                        generation,
                        Pipeline::new(&installed.model, self.pipeline.clone())?,
                        installed,
                    ),
                });
            }
            summary.samples += 1;
            self.shared.samples.fetch_add(1, Ordering::Relaxed);
            let Some((_, pipeline, installed)) = active.as_mut() else {
                summary.without_model += 1;
                continue;
            };
            let t0 = Instant::now();
            let out = pipeline.push(&sample)?;
            latencies.push(t0.elapsed().as_secs_f64() * 1e6);
            for step in &out.steps {
                summary.steps += 1;
                summary.step_classes[step.class.index()] += 1;
                let message = StepMessage {
                    device: self.keys.device().to_string(),
                    model_id: installed.manifest.model_id.clone(),
                    k: step.detected_at,
                    leg: step.leg.name().to_string(),
                    t1: step.t1,
                    t2: step.t2,
                    t3: step.t3,
                    class: step.class.name().to_string(),
                    probs: step.probs.to_vec(),
                    gain: self.pipeline.reference.gains.of(step.class) as f32,
                };
                if let Ok(json) = serde_json::to_vec(&message) {
                    self.session
                        .put(self.keys.modes(), json)
                        .wait()
                        .map_err(BridgeError::zenoh(format!("put {}", self.keys.modes())))?;
                }
            }
            on_output(&out);
        }
        summary.wall_s = start.elapsed().as_secs_f64();
        fill_latency(&mut summary, latencies);
        Ok(summary)
    }
}

fn fill_latency(summary: &mut RunSummary, mut us: Vec<f64>) {
    if us.is_empty() {
        return;
    }
    us.sort_by(f64::total_cmp);
    let at = |q: f64| us[((us.len() - 1) as f64 * q).round() as usize];
    summary.latency_mean_us = us.iter().sum::<f64>() / us.len() as f64;
    summary.latency_p50_us = at(0.5);
    summary.latency_p99_us = at(0.99);
    summary.latency_max_us = at(1.0);
}
