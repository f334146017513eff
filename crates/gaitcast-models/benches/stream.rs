//! Streaming TCN inference per sample against the batch pass per sample, measured in the same
//! run (issue 14: the suit runtime's 9–10 µs per sample today, goal ≤ 3 µs mean, p99 ≤ 10 µs).
//!
//! ```text
//! cargo bench --workspace --bench stream               # the bench profile (release, cold build)
//! cargo bench --workspace --bench stream --profile dev # the profile `gaitcast` runs in
//! ```
//!
//! The network is the paper's TCN (channels 16, 32, 64, kernel 5, dilations 1, 2, 4, N = 60:
//! 121 offsets × 3 classes per step), untrained: the cost does not depend on the weights' values.
//! After criterion's figures a `RATIO` line gives the streaming mean and p99 per sample (each
//! push timed alone), the batch pass per sample and their ratio. Nothing here is asserted.

use std::time::{Duration, Instant};

use criterion::{BenchmarkId, Criterion, Throughput};
use gaitcast_data::synth::{SynthConfig, generate};
use gaitcast_data::{Class, Sequence};
use gaitcast_models::init::ModelRng;
use gaitcast_models::{
    Architecture, ComputeDevice, ModelMeta, Normalization, TcnConfig, TcnStreamer, TrainedModel,
};
use rand::SeedableRng;

const FEATURES: [&str; 2] = ["left_thigh_angle", "right_thigh_angle"];

/// The paper's TCN over the two thigh angles, untrained.
fn paper_tcn() -> TrainedModel {
    let arch = Architecture::Tcn(
        TcnConfig::new(2)
            .with_channels(vec![16, 32, 64])
            .with_kernel_size(5)
            .with_dilations(vec![1, 2, 4])
            .with_target_half(60),
    );
    let device = ComputeDevice::Flex.device();
    let network = arch
        .init(&device, &mut ModelRng::seed_from_u64(0))
        .expect("a valid architecture");
    let meta = ModelMeta {
        architecture: arch,
        features: FEATURES.map(String::from).to_vec(),
        classes: Class::ALL.to_vec(),
        rate_hz: 30.0,
        normalization: Normalization {
            mean: vec![0.0, 0.0],
            std: vec![20.0, 20.0],
        },
        training: None,
    };
    TrainedModel::new(meta, network, device).expect("a consistent model")
}

/// One synthetic walking sequence (its thigh angles are the inputs).
fn sequence() -> Sequence {
    generate(&SynthConfig::default())
        .expect("synthetic data")
        .into_iter()
        .max_by_key(|s| s.len())
        .expect("a sequence")
}

fn samples(seq: &Sequence) -> Vec<[f32; 2]> {
    let cols: Vec<&[f32]> = FEATURES
        .iter()
        .map(|f| seq.feature(f).expect("the synthetic set has the angles"))
        .collect();
    (0..seq.len()).map(|t| [cols[0][t], cols[1][t]]).collect()
}

fn bench(c: &mut Criterion, model: &TrainedModel, seq: &Sequence) {
    let samples = samples(seq);
    let mut group = c.benchmark_group("tcn_per_sample");
    group.throughput(Throughput::Elements(1));
    let mut stream = TcnStreamer::new(model).expect("a TCN streams");
    let mut i = 0usize;
    group.bench_function("streaming_push", |b| {
        b.iter(|| {
            let out = stream.push(&samples[i % samples.len()]).expect("pushes");
            i += 1;
            std::hint::black_box(out[0])
        })
    });
    group.throughput(Throughput::Elements(seq.len() as u64));
    group.sample_size(10);
    group.bench_with_input(BenchmarkId::new("batch", seq.len()), seq, |b, seq| {
        b.iter(|| std::hint::black_box(model.predict_sequence(seq).expect("predicts").len()))
    });
    group.finish();
}

/// Streaming per push (each timed alone) and batch per sample, side by side.
fn ratio(model: &TrainedModel, seq: &Sequence) {
    let samples = samples(seq);
    let mut stream = TcnStreamer::new(model).expect("a TCN streams");
    for s in samples.iter().take(1000) {
        stream.push(s).expect("pushes");
    }
    let pushes = 20_000;
    let mut each: Vec<Duration> = Vec::with_capacity(pushes);
    for k in 0..pushes {
        let s = &samples[k % samples.len()];
        let t = Instant::now();
        let out = stream.push(s).expect("pushes");
        std::hint::black_box(out[0]);
        each.push(t.elapsed());
    }
    each.sort();
    let us = |d: Duration| d.as_secs_f64() * 1e6;
    let mean = each.iter().map(|d| us(*d)).sum::<f64>() / pushes as f64;
    let p50 = us(each[pushes / 2]);
    let p99 = us(each[pushes * 99 / 100]);
    let mut batch: Vec<f64> = (0..5)
        .map(|_| {
            let t = Instant::now();
            std::hint::black_box(model.predict_sequence(seq).expect("predicts").len());
            us(t.elapsed()) / seq.len() as f64
        })
        .collect();
    batch.sort_by(f64::total_cmp);
    let batch = batch[batch.len() / 2];
    println!(
        "RATIO streaming TCN per sample: mean {mean:.2} µs, p50 {p50:.2} µs, p99 {p99:.2} µs \
         over {pushes} pushes (goal: mean ≤ 3 µs, p99 ≤ 10 µs); batch pass {batch:.3} µs per \
         sample over {} samples (median of 5); streaming / batch = {:.1}×",
        seq.len(),
        mean / batch
    );
}

fn main() {
    let model = paper_tcn();
    let seq = sequence();
    let mut c = Criterion::default()
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3))
        .configure_from_args();
    bench(&mut c, &model, &seq);
    c.final_summary();
    ratio(&model, &seq);
}
