//! The suit pipeline per sample (streaming TCN + gait phase + step estimate + reference)
//! against the streaming TCN alone per sample, measured in the same run.
//!
//! ```text
//! cargo bench --workspace --bench pipeline               # the bench profile (release)
//! cargo bench --workspace --bench pipeline --profile dev # the profile `gaitcast suit` runs in
//! ```
//!
//! The network is the paper's TCN (channels 16, 32, 64, kernel 5, dilations 1, 2, 4, N = 60),
//! untrained; the samples are a synthetic walking sequence with its thigh velocities, so the
//! phase estimator detects steps and the pipeline classifies them as on a suit. After
//! criterion's figures a `RATIO` line gives mean and p99 per sample of both (each push timed
//! alone) and the pipeline's cost over the TCN's. Nothing here is asserted.

use std::time::{Duration, Instant};

use criterion::{Criterion, Throughput};
use gaitcast_data::Class;
use gaitcast_data::synth::{SynthConfig, generate};
use gaitcast_models::init::ModelRng;
use gaitcast_models::{
    Architecture, ComputeDevice, ModelMeta, Normalization, TcnConfig, TcnStreamer, TrainedModel,
};
use gaitcast_suit::{Pipeline, PipelineConfig, Sample, samples_from_sequence};
use rand::SeedableRng;

const FEATURES: [&str; 2] = ["left_thigh_angle", "right_thigh_angle"];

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

fn walking_samples() -> Vec<Sample> {
    let seq = generate(&SynthConfig::default())
        .expect("synthetic data")
        .into_iter()
        .max_by_key(|s| s.len())
        .expect("a sequence");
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

/// Mean and p99 in µs of `n` pushes, each timed alone, after 1000 untimed ones.
fn per_push(n: usize, mut push: impl FnMut(usize)) -> (f64, f64) {
    for k in 0..1000 {
        push(k);
    }
    let mut each: Vec<f64> = (0..n)
        .map(|k| {
            let t = Instant::now();
            push(1000 + k);
            t.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    let mean = each.iter().sum::<f64>() / n as f64;
    each.sort_by(f64::total_cmp);
    (mean, each[n * 99 / 100])
}

fn ratio(model: &TrainedModel, samples: &[Sample]) {
    let n = 20_000;
    let mut pipeline = Pipeline::new(model, PipelineConfig::default()).expect("a pipeline");
    let mut steps = 0usize;
    let (p_mean, p_p99) = per_push(n, |k| {
        let out = pipeline.push(&samples[k % samples.len()]).expect("pushes");
        steps += out.steps.len();
    });
    let mut stream = TcnStreamer::new(model).expect("a TCN streams");
    let (s_mean, s_p99) = per_push(n, |k| {
        std::hint::black_box(
            stream
                .push(&samples[k % samples.len()].features)
                .expect("pushes")[0],
        );
    });
    println!(
        "RATIO suit pipeline per sample: mean {p_mean:.2} µs, p99 {p_p99:.2} µs ({steps} steps \
         classified in {} samples); streaming TCN alone: mean {s_mean:.2} µs, p99 {s_p99:.2} µs; \
         pipeline / TCN = {:.2}× (mean), controller ≈ {:.2} µs per sample",
        n + 1000,
        p_mean / s_mean,
        p_mean - s_mean
    );
}

fn main() {
    let model = paper_tcn();
    let samples = walking_samples();
    let mut c = Criterion::default()
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3))
        .configure_from_args();
    bench(&mut c, &model, &samples);
    c.final_summary();
    ratio(&model, &samples);
}
