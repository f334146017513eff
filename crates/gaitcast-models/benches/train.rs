//! A TCN training step at the default training shape (batch 32 × crops of 56 + 512 samples,
//! N = 60) through the public training API, against the inference pass over the same number of
//! samples, measured in the same run; and a fingerprint of a short training run to compare
//! across thread counts (`RAYON_NUM_THREADS=1`, then 2: the same line).
//!
//! ```text
//! cargo bench --workspace --bench train               # the bench profile (release, cold build)
//! cargo bench --workspace --bench train --profile dev # the profile `gaitcast run` trains in
//! ```
//!
//! An iteration is one epoch of [`STEPS`] optimiser steps without validation (crop planning,
//! batch building, forward, the target-window loss, backward, AdamW), timed whole; the `RATIO`
//! line divides by the steps and compares with `predict_sequence` over 32 × 568 samples.
//! `bench/run.sh` stays the comparison with PyTorch. Nothing here is asserted.

use std::time::{Duration, Instant};

use criterion::{Criterion, SamplingMode};
use gaitcast_data::Sequence;
use gaitcast_data::synth::{SynthConfig, generate};
use gaitcast_models::{Architecture, TcnConfig, TrainConfig, Training};

const STEPS: usize = 2;

fn features() -> Vec<String> {
    vec!["left_thigh_angle".into(), "right_thigh_angle".into()]
}

fn arch() -> Architecture {
    Architecture::Tcn(TcnConfig::new(2).with_target_half(60))
}

fn epoch_config() -> TrainConfig {
    TrainConfig::new()
        .with_max_epochs(1)
        .with_min_epochs(1)
        .with_max_steps_per_epoch(Some(STEPS))
}

fn data() -> Vec<Sequence> {
    generate(&SynthConfig::default()).expect("synthetic data")
}

fn bench(c: &mut Criterion, seqs: &[Sequence]) {
    let fit: Vec<&Sequence> = seqs.iter().filter(|s| s.user.as_str() != "u01").collect();
    let mut group = c.benchmark_group("tcn_training");
    // An iteration takes about a second: every sample one iteration, ten samples.
    group.sampling_mode(SamplingMode::Flat).sample_size(10);
    group.bench_function(format!("epoch_of_{STEPS}_steps_batch32x568"), |b| {
        b.iter(|| {
            let out = Training::new(&arch(), &features(), &fit, &[], &epoch_config())
                .run()
                .expect("trains");
            std::hint::black_box(out.log.epochs.len())
        })
    });
    group.finish();
}

/// Seconds per training step (median of 3 epochs) against the inference pass over the same
/// samples, and the reproducibility fingerprint.
fn ratio(seqs: &[Sequence]) {
    let fit: Vec<&Sequence> = seqs.iter().filter(|s| s.user.as_str() != "u01").collect();
    let mut per_step: Vec<f64> = (0..3)
        .map(|_| {
            let t = Instant::now();
            Training::new(&arch(), &features(), &fit, &[], &epoch_config())
                .run()
                .expect("trains");
            t.elapsed().as_secs_f64() / STEPS as f64
        })
        .collect();
    per_step.sort_by(f64::total_cmp);
    let step = per_step[1];
    let model = Training::new(&arch(), &features(), &fit, &[], &epoch_config())
        .run()
        .expect("trains")
        .model;
    // One sequence of the step's 32 × 568 samples: the forward pass alone, without gradients.
    let long = fit
        .iter()
        .copied()
        .max_by_key(|s| s.len())
        .expect("a sequence");
    let n = 32 * 568;
    let mut columns = long.columns.clone();
    for col in &mut columns {
        let src = col.clone();
        *col = (0..n).map(|t| src[t % src.len()]).collect();
    }
    let probe = Sequence {
        columns,
        labels: (0..n).map(|t| long.labels[t % long.len()]).collect(),
        ..long.clone()
    };
    let mut forward: Vec<f64> = (0..3)
        .map(|_| {
            let t = Instant::now();
            std::hint::black_box(model.predict_sequence(&probe).expect("predicts").len());
            t.elapsed().as_secs_f64()
        })
        .collect();
    forward.sort_by(f64::total_cmp);
    let fwd = forward[1];
    println!(
        "RATIO TCN training step (batch 32 × 568, N = 60, {} threads): {:.1} ms per step \
         (median of 3 epochs of {STEPS}); inference over the same {n} samples {:.1} ms; \
         step / inference = {:.1}×",
        std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "all".into()),
        step * 1e3,
        fwd * 1e3,
        step / fwd
    );
    // The same line for any thread count or process: training is bit-reproducible.
    let val: Vec<&Sequence> = seqs.iter().filter(|s| s.user.as_str() == "u01").collect();
    let small = Architecture::Tcn(
        TcnConfig::new(2)
            .with_channels(vec![8, 8, 8])
            .with_target_half(15),
    );
    let cfg = TrainConfig::new()
        .with_max_epochs(2)
        .with_batch_size(4)
        .with_crop_len(128)
        .with_max_steps_per_epoch(Some(3));
    let out = Training::new(&small, &features(), &fit, &val, &cfg)
        .run()
        .expect("trains");
    let probs = out.model.predict_sequence(val[0]).expect("predicts");
    let bits = probs
        .iter()
        .fold(0u64, |h, p| h.rotate_left(5) ^ u64::from(p.to_bits()));
    let losses: Vec<f64> = out.log.epochs.iter().map(|e| e.train_loss).collect();
    println!("FINGERPRINT {bits:016x} losses {losses:?}");
}

fn main() {
    let seqs = data();
    let mut c = Criterion::default()
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(10))
        .configure_from_args();
    bench(&mut c, &seqs);
    c.final_summary();
    ratio(&seqs);
}
