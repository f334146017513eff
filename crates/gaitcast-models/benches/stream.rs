//! Streaming TCN inference per sample: the fast path ([`TcnStreamer`], AVX2 + FMA where the CPU
//! has them) against the first streamer ([`ReferenceStreamer`], the baseline) and the portable
//! kernel, measured side by side in the same run; the batch pass per sample for scale
//! (the goal: ≤ 3 µs mean, p99 ≤ 10 µs per sample, against the first streamer's 9–10 µs).
//!
//! ```text
//! cargo bench --workspace --bench stream               # the bench profile (release, cold build)
//! cargo bench --workspace --bench stream --profile dev # the profile `gaitcast` runs in
//! ```
//!
//! The network is the paper's TCN (channels 16, 32, 64, kernel 5, dilations 1, 2, 4, N = 60:
//! 121 offsets × 3 classes per step), untrained: the cost does not depend on the weights' values.
//! After criterion's figures a `RATIO` line gives, per streamer, mean, p50 and p99 per sample
//! (each push timed alone; the streamers take turns, 20 rounds of 1,000 pushes each, so the
//! machine's load falls on all of them alike) and fast / reference; then the batch pass per
//! sample, and the floor: the same weights read once per call with nothing computed (a push
//! reads each weight once, so no push on this kernel can be faster), and the same push returning
//! the logits without the softmax. Nothing here is asserted.

use std::time::Instant;

use criterion::{BenchmarkId, Criterion, Throughput};
use gaitcast_data::Sequence;
use gaitcast_models::stream::timing::side_by_side;
use gaitcast_models::stream::{ReferenceStreamer, StreamKernel};
use gaitcast_models::{TcnStreamer, TrainedModel};

// The paper's TCN, the synthetic walk and `main`'s run, shared with the suit pipeline's bench.
mod common;
use common::FEATURES;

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
    for kernel in [StreamKernel::Avx2Fma, StreamKernel::Portable] {
        let Ok(mut stream) = TcnStreamer::with_kernel(model, kernel) else {
            continue;
        };
        let mut i = 0usize;
        group.bench_function(format!("streaming_push/{}", kernel.name()), |b| {
            b.iter(|| {
                let out = stream.push(&samples[i % samples.len()]).expect("pushes");
                i += 1;
                std::hint::black_box(out[0])
            })
        });
    }
    let mut reference = ReferenceStreamer::new(model).expect("a TCN streams");
    let mut i = 0usize;
    group.bench_function("reference_push", |b| {
        b.iter(|| {
            let out = reference.push(&samples[i % samples.len()]).expect("pushes");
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

/// The streamers per push, side by side, and the batch pass per sample.
fn ratio(model: &TrainedModel, seq: &Sequence) {
    let samples = samples(seq);
    let at = |k: usize| &samples[k % samples.len()];
    let mut fast = TcnStreamer::new(model).expect("a TCN streams");
    let kernel = fast.kernel();
    let mut portable =
        TcnStreamer::with_kernel(model, StreamKernel::Portable).expect("a TCN streams");
    let mut reference = ReferenceStreamer::new(model).expect("a TCN streams");
    let mut push_fast = |k: usize| {
        std::hint::black_box(fast.push(at(k)).expect("pushes")[0]);
    };
    // The same push without the softmax (the logits, offset-major): what the softmax costs.
    let mut logits_only = TcnStreamer::new(model).expect("a TCN streams");
    let mut push_logits = |k: usize| {
        std::hint::black_box(logits_only.push_logits(at(k)).expect("pushes")[0]);
    };
    let mut push_portable = |k: usize| {
        std::hint::black_box(portable.push(at(k)).expect("pushes")[0]);
    };
    let mut push_reference = |k: usize| {
        std::hint::black_box(reference.push(at(k)).expect("pushes")[0]);
    };
    // The floor: the fast streamer's weights read once, nothing computed.
    let floor_reader = TcnStreamer::new(model).expect("a TCN streams");
    let weight_kb = floor_reader.weight_bytes() as f64 / 1024.0;
    let mut read_weights = |_: usize| {
        std::hint::black_box(floor_reader.read_weights());
    };
    let summaries = side_by_side(
        1000,
        20,
        1000,
        &mut [
            &mut push_fast as &mut dyn FnMut(usize),
            &mut push_logits,
            &mut push_portable,
            &mut push_reference,
            &mut read_weights,
        ],
    );
    let [f, lg, p, r, w] = summaries[..] else {
        unreachable!("one summary per streamer and one for the floor")
    };
    let mut batch: Vec<f64> = (0..5)
        .map(|_| {
            let t = Instant::now();
            std::hint::black_box(model.predict_sequence(seq).expect("predicts").len());
            t.elapsed().as_secs_f64() * 1e6 / seq.len() as f64
        })
        .collect();
    batch.sort_by(f64::total_cmp);
    let batch = batch[batch.len() / 2];
    println!(
        "RATIO streaming TCN per sample, {} kernel: {} (goal: mean ≤ 3 µs, p99 ≤ 10 µs); \
         reference streamer (baseline): {}; fast / reference = {:.2}× (mean), {:.2}× (p99); \
         portable kernel: {}; batch pass {batch:.3} µs per sample over {} samples (median of \
         5), fast / batch = {:.1}×; reading the {weight_kb:.0} KiB of weights alone (the \
         floor, same kernel): {}, fast / floor = {:.2}× (mean); the same push returning the \
         logits (no softmax): {}",
        kernel.name(),
        f.describe(),
        r.describe(),
        f.mean_us / r.mean_us,
        f.p99_us / r.p99_us,
        p.describe(),
        seq.len(),
        f.mean_us / batch,
        w.describe(),
        f.mean_us / w.mean_us,
        lg.describe()
    );
}

fn main() {
    common::run(&common::walking_sequence(), bench, ratio);
}
