//! The suit pipeline per sample (streaming TCN + gait phase + step estimate + reference)
//! against the streaming TCN alone per sample, measured side by side in the same run, with the
//! first streamer (`ReferenceStreamer`, the pipeline's earlier TCN) beside them.
//!
//! ```text
//! cargo bench --workspace --bench pipeline               # the bench profile (release)
//! cargo bench --workspace --bench pipeline --profile dev # the profile `gaitcast suit` runs in
//! ```
//!
//! The network is the paper's TCN (channels 16, 32, 64, kernel 5, dilations 1, 2, 4, N = 60),
//! untrained; the samples are a synthetic walking sequence with its thigh velocities, so the
//! phase estimator detects steps and the pipeline classifies them as on a suit. After
//! criterion's figures a `RATIO` line gives mean, p50 and p99 per sample of each (each push
//! timed alone; they take turns, 20 rounds of 1,000 pushes) and the pipeline's cost over the
//! TCN's. Nothing here is asserted.

use criterion::{Criterion, Throughput};
use gaitcast_models::stream::ReferenceStreamer;
use gaitcast_models::stream::timing::side_by_side;
use gaitcast_models::{TcnStreamer, TrainedModel};
use gaitcast_suit::{Pipeline, PipelineConfig, Sample, samples_from_sequence};

// The paper's TCN, the synthetic walk and `main`'s run, as the streaming TCN's bench has them.
#[path = "../../gaitcast-models/benches/common/mod.rs"]
mod common;
use common::FEATURES;

fn walking_samples() -> Vec<Sample> {
    let seq = common::walking_sequence();
    let features = FEATURES.map(String::from).to_vec();
    samples_from_sequence(&seq, &features).expect("the synthetic set has angles and velocities")
}

fn bench(c: &mut Criterion, model: &TrainedModel, samples: &[Sample]) {
    let mut group = c.benchmark_group("suit_per_sample");
    group.throughput(Throughput::Elements(1));
    let mut pipeline = Pipeline::new(model, PipelineConfig::default()).expect("a pipeline");
    let mut i = 0usize;
    group.bench_function("pipeline_push", |b| {
        b.iter(|| {
            let out = pipeline.push(&samples[i % samples.len()]).expect("pushes");
            i += 1;
            std::hint::black_box(out.reference[0])
        })
    });
    let mut stream = TcnStreamer::new(model).expect("a TCN streams");
    let mut j = 0usize;
    group.bench_function("tcn_push", |b| {
        b.iter(|| {
            let out = stream
                .push(&samples[j % samples.len()].features)
                .expect("pushes");
            j += 1;
            std::hint::black_box(out[0])
        })
    });
    group.finish();
}

fn ratio(model: &TrainedModel, samples: &[Sample]) {
    let at = |k: usize| &samples[k % samples.len()];
    let mut pipeline = Pipeline::new(model, PipelineConfig::default()).expect("a pipeline");
    let mut stream = TcnStreamer::new(model).expect("a TCN streams");
    let kernel = stream.kernel();
    let mut reference = ReferenceStreamer::new(model).expect("a TCN streams");
    let mut steps = 0usize;
    let mut push_pipeline = |k: usize| {
        steps += pipeline.push(at(k)).expect("pushes").steps.len();
    };
    let mut push_tcn = |k: usize| {
        std::hint::black_box(stream.push(&at(k).features).expect("pushes")[0]);
    };
    let mut push_reference = |k: usize| {
        std::hint::black_box(reference.push(&at(k).features).expect("pushes")[0]);
    };
    let (warmup, rounds, per_round) = (1000, 20, 1000);
    let summaries = side_by_side(
        warmup,
        rounds,
        per_round,
        &mut [
            &mut push_pipeline as &mut dyn FnMut(usize),
            &mut push_tcn,
            &mut push_reference,
        ],
    );
    let [p, s, r] = summaries[..] else {
        unreachable!("one summary per function")
    };
    println!(
        "RATIO suit pipeline per sample: {} ({steps} steps classified in {} samples); streaming \
         TCN alone ({} kernel): {}; pipeline / TCN = {:.2}× (mean), controller ≈ {:.2} µs per \
         sample; the reference streamer alone: {} (the pipeline's earlier TCN: \
         fast / reference = {:.2}× mean)",
        p.describe(),
        warmup + rounds * per_round,
        kernel.name(),
        s.describe(),
        p.mean_us / s.mean_us,
        p.mean_us - s.mean_us,
        r.describe(),
        s.mean_us / r.mean_us
    );
}

fn main() {
    common::run(walking_samples().as_slice(), bench, ratio);
}
