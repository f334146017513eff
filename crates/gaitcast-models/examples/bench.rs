//! Speed of the models crate on this machine: streaming inference per sample (against the
//! batch pass, in the same process), training time per epoch on the synthetic protocol, and
//! the cost of one training step at the default `TrainConfig` shape (batch 32 × crops of
//! 56 + 512 samples), TCN and Transformer, for comparison with `bench/pytorch_tcn.py`.
//!
//! ```text
//! cargo run --example bench [-- --users 5 --epochs 2 --stream 20000 --parts stream,train,steps
//!                               --steps 10 --reps 3 --tf-shape-steps 0]
//! ```
//!
//! `--parts steps` alone is what `bench/run.sh` runs. It prints `RESULT gaitcast …` lines:
//! the median seconds per optimiser step of the TCN (no validation; the first epoch of
//! `--steps` steps is a warm-up, then `--reps` timed epochs), one full epoch of the synthetic
//! protocol without validation (its steps and seconds) — once with the fused kernel
//! (`RESULT gaitcast tcn`, the default `TrainKernel::Fused`) and once through burn's autodiff
//! (`RESULT gaitcast tcn-burn`), back to back, each with its GFLOP per step — then the fused
//! step's parts (`--parts fused-parts` prints only those, for a profiler), the Transformer at the TCN's shape
//! (one epoch of `--tf-shape-steps` steps, no warm-up: a step takes about a minute and 12 GB on
//! two cores; 0, the default, skips it; `bench/run.sh` asks for 1) and at its own default
//! shape (batch 8 × 64) against the TCN at that shape.
//!
//! Prints numbers only; nothing here is asserted (see the crate's tests for behaviour).

use std::time::Instant;

use burn::prelude::*;
use gaitcast_data::Class;
use gaitcast_data::synth::{SynthConfig, generate};
use gaitcast_models::fast::profile_steps;
use gaitcast_models::init::ModelRng;
use gaitcast_models::{
    Architecture, ModelMeta, Normalization, TcnConfig, TcnStreamer, TrainConfig, TrainKernel,
    TrainedModel, Training, TransformerConfig,
};
use rand::SeedableRng;

mod common;
use common::{arg, seconds_per_step, step_gflop, text_arg};

fn parts() -> Vec<String> {
    text_arg("--parts").map_or_else(
        || vec!["stream".into(), "train".into(), "steps".into()],
        |v| v.split(',').map(str::to_string).collect(),
    )
}

/// The per-step figures at the default `TrainConfig` shape (see the module docs).
fn step_bench(
    features: &[String],
    fit: &[&gaitcast_data::Sequence],
) -> Result<(), Box<dyn std::error::Error>> {
    let steps = arg("--steps", 10);
    let reps = arg("--reps", 3);
    let tf_steps = arg("--tf-shape-steps", 0);
    let threads = std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "all".into());
    let tcn = Architecture::Tcn(TcnConfig::new(2));
    let base = TrainConfig::new();
    println!(
        "training steps at the default shape: batch {} × ({} + {}) samples, RAYON_NUM_THREADS {threads}",
        base.batch_size,
        tcn.input_window() - 1,
        base.crop_len
    );
    let capped = base
        .clone()
        .with_max_epochs(reps + 1)
        .with_patience(reps + 1)
        .with_max_steps_per_epoch(Some(steps));
    let gflop = step_gflop(&TcnConfig::new(2), base.batch_size, base.crop_len);
    // The fused kernel (the default) and burn's autodiff, back to back in this process.
    let mut fused_min = f64::NAN;
    for (label, kernel) in [("tcn", TrainKernel::Fused), ("tcn-burn", TrainKernel::Burn)] {
        let capped = capped.clone().with_kernel(Some(kernel));
        let (step, min, _, _) = seconds_per_step(&tcn, features, fit, &capped, 1)?;
        println!(
            "  {label} ({kernel:?}): {:.1} ms/step median, {:.1} min ({reps} epochs of {steps} \
             steps after one warm-up epoch); {gflop:.2} GFLOP/step = {:.1} GFLOP/s at the min",
            step * 1e3,
            min * 1e3,
            gflop / min
        );
        // One whole epoch of the synthetic protocol, no validation.
        let t0 = Instant::now();
        let one = base.clone().with_max_epochs(1).with_kernel(Some(kernel));
        let (_, _, epoch_steps, _) = seconds_per_step(&tcn, features, fit, &one, 0)?;
        let epoch_s = t0.elapsed().as_secs_f64();
        println!(
            "  {label}: one full epoch without validation: {epoch_steps} steps in {epoch_s:.2} s \
             (training call included)"
        );
        println!(
            "RESULT gaitcast {label} step_s={step:.6} step_min_s={min:.6} \
             steps_per_epoch={epoch_steps} epoch_s={epoch_s:.4} gflop_per_step={gflop:.4}"
        );
        if kernel == TrainKernel::Fused {
            fused_min = min;
        }
    }
    // Where the fused step's time goes (real batches of the same data).
    let (parts, batch_time) = profile_steps(&TcnConfig::new(2), features, fit, &base, 2, steps)?;
    let per_step: Vec<String> = parts
        .per_step_ms()
        .iter()
        .map(|(l, ms)| format!("{l} {ms:.1}"))
        .collect();
    println!(
        "  fused step parts ({} kernels), ms/step over {steps} steps: batch building {:.1}, {}",
        gaitcast_models::fast::kernel_lanes(),
        batch_time.as_secs_f64() * 1e3 / steps as f64,
        per_step.join(", ")
    );
    let tcn_min = fused_min;
    let tf = Architecture::Transformer(TransformerConfig::new(2));
    if tf_steps > 0 {
        // A step here takes about a minute on two cores: no warm-up epoch.
        let cfg = base
            .clone()
            .with_max_epochs(1)
            .with_max_steps_per_epoch(Some(tf_steps));
        let (tf_step, _, _, _) = seconds_per_step(&tf, features, fit, &cfg, 0)?;
        println!(
            "  transformer at the same shape: {:.1} ms/step ({tf_steps} timed steps); \
             transformer / tcn (min) = {:.1}",
            tf_step * 1e3,
            tf_step / tcn_min
        );
        println!(
            "RESULT gaitcast transformer step_s={tf_step:.6} ratio_to_tcn_min={:.3}",
            tf_step / tcn_min
        );
    }
    // The Transformer's own default shape (batch 8 × 64), the TCN at that shape too.
    let small = TrainConfig::transformer()
        .with_max_epochs(reps + 1)
        .with_patience(reps + 1)
        .with_max_steps_per_epoch(Some(steps));
    let (_, tf_small, _, _) = seconds_per_step(&tf, features, fit, &small, 1)?;
    let (_, tcn_small, _, _) = seconds_per_step(&tcn, features, fit, &small, 1)?;
    println!(
        "  at batch {} × {}: transformer {:.1} ms/step, tcn {:.1} ms/step (min over epochs); \
         transformer / tcn = {:.1}",
        small.batch_size,
        small.crop_len,
        tf_small * 1e3,
        tcn_small * 1e3,
        tf_small / tcn_small
    );
    println!(
        "RESULT gaitcast small-shape transformer_step_s={tf_small:.6} tcn_step_s={tcn_small:.6} ratio={:.3}",
        tf_small / tcn_small
    );
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let parts = parts();
    let users = arg("--users", 5);
    let epochs = arg("--epochs", 2);
    let stream_len = arg("--stream", 20_000);
    let tf_steps = arg("--tf-steps", 20);
    let features = vec![
        "left_thigh_angle".to_string(),
        "right_thigh_angle".to_string(),
    ];

    if parts.iter().any(|p| p == "stream") {
        stream_bench(&features, stream_len)?;
    }
    // The synthetic protocol: u01 validates, the others train.
    let seqs = generate(&SynthConfig {
        users,
        seed: 0,
        rate_hz: 30.0,
    })?;
    let samples: usize = seqs.iter().map(|s| s.len()).sum();
    let (val, fit): (Vec<_>, Vec<_>) = seqs.iter().partition(|s| s.user.as_str() == "u01");
    let fit_samples: usize = fit.iter().map(|s| s.len()).sum();
    println!(
        "synthetic: {} users, {} sequences, {samples} samples; training on {} sequences \
         ({fit_samples} samples), validating on {}",
        users,
        seqs.len(),
        fit.len(),
        val.len()
    );
    if parts.iter().any(|p| p == "train") {
        train_bench(&features, &fit, &val, epochs, tf_steps)?;
    }
    if parts.iter().any(|p| p == "steps") {
        step_bench(&features, &fit)?;
    }
    if parts.iter().any(|p| p == "fused-parts") {
        // The fused step's parts alone (for a profiler): --steps steps after 2 warm-up steps.
        let steps = arg("--steps", 10);
        let (parts, batch_time) = profile_steps(
            &TcnConfig::new(2),
            &features,
            &fit,
            &TrainConfig::new(),
            2,
            steps,
        )?;
        let per_step: Vec<String> = parts
            .per_step_ms()
            .iter()
            .map(|(l, ms)| format!("{l} {ms:.1}"))
            .collect();
        println!(
            "fused step parts, ms/step over {steps} steps: batch building {:.1}, {}",
            batch_time.as_secs_f64() * 1e3 / steps as f64,
            per_step.join(", ")
        );
    }
    Ok(())
}

/// Streaming against the batch pass, default TCN (random weights; speed does not care).
fn stream_bench(features: &[String], stream_len: usize) -> Result<(), Box<dyn std::error::Error>> {
    let features = features.to_vec();
    let arch = Architecture::Tcn(TcnConfig::new(2));
    let device = Device::flex();
    let network = arch.init(&device, &mut ModelRng::seed_from_u64(0))?;
    let meta = ModelMeta {
        architecture: arch,
        features: features.clone(),
        classes: Class::ALL.to_vec(),
        rate_hz: 30.0,
        normalization: Normalization::identity(2),
        training: None,
    };
    let model = TrainedModel::new(meta, network, device)?;
    let x: Vec<[f32; 2]> = (0..stream_len)
        .map(|t| {
            let p = t as f32 * 0.2;
            [20.0 * p.sin(), 20.0 * (p + 3.1).sin()]
        })
        .collect();
    let mut stream = TcnStreamer::new(&model)?;
    for s in x.iter().take(1000) {
        stream.push(s)?; // warm-up
    }
    stream.reset();
    let t0 = Instant::now();
    let mut checksum = 0f32;
    for s in &x {
        checksum += stream.push(s)?[0];
    }
    let stream_us = t0.elapsed().as_secs_f64() * 1e6 / stream_len as f64;
    let cols: Vec<Vec<f32>> = (0..2).map(|f| x.iter().map(|s| s[f]).collect()).collect();
    let col_refs: Vec<&[f32]> = cols.iter().map(Vec::as_slice).collect();
    let t0 = Instant::now();
    let batch = model.predict_columns(&col_refs)?;
    let batch_us = t0.elapsed().as_secs_f64() * 1e6 / stream_len as f64;
    println!(
        "TCN {} params: streaming {stream_us:.2} µs/sample (one core), batch pass {batch_us:.2} \
         µs/sample; ratio {:.2} (checksum {checksum:.3}, {} outputs)",
        model.parameter_count(),
        stream_us / batch_us,
        batch.len()
    );
    Ok(())
}

/// Training time per epoch on the synthetic protocol (validation included), TCN and a few
/// Transformer steps at its default shape.
fn train_bench(
    features: &[String],
    fit: &[&gaitcast_data::Sequence],
    val: &[&gaitcast_data::Sequence],
    epochs: usize,
    tf_steps: usize,
) -> Result<(), Box<dyn std::error::Error>> {
    let features = features.to_vec();
    let (fit, val) = (fit.to_vec(), val.to_vec());
    let cfg = TrainConfig::new()
        .with_max_epochs(epochs)
        .with_patience(epochs);
    let arch = Architecture::Tcn(TcnConfig::new(2));
    let t0 = Instant::now();
    let out = Training::new(&arch, &features, &fit, &val, &cfg)
        .progress(&mut |e| {
            println!(
                "  tcn epoch {}: {} steps, train loss {:.4}, val loss {:.4}, val AUROC@0 {:.3}, \
             {:.1} s ({:.0} ms/step incl. validation)",
                e.epoch,
                e.steps,
                e.train_loss,
                e.val_loss.unwrap_or(f64::NAN),
                e.val_auroc0.unwrap_or(f64::NAN),
                e.seconds,
                e.seconds * 1e3 / e.steps as f64
            )
        })
        .run()?;
    println!("  tcn total {:.1} s", t0.elapsed().as_secs_f64());
    let _ = out;

    let arch = Architecture::Transformer(TransformerConfig::new(2));
    let cfg = TrainConfig::transformer()
        .with_max_epochs(1)
        .with_max_steps_per_epoch(Some(tf_steps))
        .with_val_auroc(false);
    let out = Training::new(&arch, &features, &fit, &[], &cfg).progress(&mut |e| {
        println!(
            "  transformer ({} crops × {} steps per batch): {} steps in {:.1} s ({:.0} ms/step)",
            cfg.batch_size,
            cfg.crop_len,
            e.steps,
            e.seconds,
            e.seconds * 1e3 / e.steps as f64
        )
    }).run()?;
    println!("  transformer {} params", out.model.parameter_count());
    Ok(())
}
