//! What a Transformer costs against the TCN, both designs side by side in one run:
//! seconds per optimiser step at the TCN's shape (batch 32 × (56 + 512) samples) and
//! seconds per training epoch at each design's default shape, on the HuGaDB fold that holds out
//! one user (`--data`) or on the synthetic protocol.
//!
//! ```text
//! cargo run --example transformer_cost -- [--data data/hugadb-v1 --hold-out p01]
//!     [--steps 5 --reps 2 --old-steps 1 --old-epoch-steps 10 --epochs 1]
//!     [--queries 11 --decoder-layers 2,1 --banded-kernels fused,burn]
//! ```
//!
//! `--banded-kernels` trains each banded variant with each kernel named: `fused` (the default
//! kernel: with one decoder layer the whole step is computed by hand, deeper decoders
//! train through burn anyway) and `burn` (burn's autodiff for the whole network), so the two
//! are compared in the same run.
//!
//! - step: the TCN and the banded design run one warm-up epoch of `--steps` steps, then
//!   `--reps` timed epochs of `--steps` (median and minimum of seconds per step); the
//!   per-window design runs `--old-steps` steps without a warm-up (a step at this shape takes
//!   about a minute and 12 GB on two cores; 0 skips it).
//! - epoch: one whole epoch without validation of the TCN (32 × 512) and of the banded design
//!   (32 × 512); the per-window design at its own default (8 × 64) for `--old-epoch-steps`
//!   steps, its epoch extrapolated from the steps a whole epoch holds (the crops of that shape
//!   over the training sequences, grouped eight at a time).
//!
//! The load average is printed first and last: other work on the machine slows every figure,
//! which is why only ratios measured in the same run are compared. Prints numbers only.

use std::time::Instant;

use gaitcast_data::Sequence;
use gaitcast_data::store::Dataset;
use gaitcast_data::synth::{SynthConfig, generate};
use gaitcast_models::transformer::TransformerDesign;
use gaitcast_models::{Architecture, TcnConfig, TrainConfig, TrainKernel, TransformerConfig};

mod common;
use common::{arg, load_average, seconds_per_step, text_arg};

/// Optimiser steps in one epoch at batch × crop over `fit` for input window M + 1: the first
/// crop of a sequence scores M + crop steps, the others crop each (the random phase moves the
/// count by at most one per sequence); crops at a sequence start and the others batch apart.
fn epoch_steps(fit: &[&Sequence], m: usize, crop: usize, batch: usize) -> usize {
    let (mut starts, mut rest) = (0usize, 0usize);
    for s in fit {
        if s.is_empty() {
            continue;
        }
        starts += 1;
        rest += s.len().saturating_sub(m + crop).div_ceil(crop);
    }
    starts.div_ceil(batch) + rest.div_ceil(batch)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let steps = arg("--steps", 5);
    let reps = arg("--reps", 2);
    let old_steps = arg("--old-steps", 1);
    let old_epoch_steps = arg("--old-epoch-steps", 10);
    let features = vec![
        "left_thigh_angle".to_string(),
        "right_thigh_angle".to_string(),
    ];
    println!("load average at the start: {}", load_average());
    let seqs = match text_arg("--data") {
        Some(dir) => Dataset::open(&dir)?.load_all()?,
        None => generate(&SynthConfig {
            users: 5,
            seed: 0,
            rate_hz: 30.0,
        })?,
    };
    let hold_out = text_arg("--hold-out").unwrap_or_else(|| "u01".into());
    let fit: Vec<&Sequence> = seqs
        .iter()
        .filter(|s| s.user.as_str() != hold_out)
        .collect();
    let samples: usize = fit.iter().map(|s| s.len()).sum();
    println!(
        "training on {} sequences ({samples} samples), every user but {hold_out}; RAYON_NUM_THREADS {}",
        fit.len(),
        std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "all".into())
    );
    let tcn = Architecture::Tcn(TcnConfig::new(2));
    // `--queries` and `--decoder-layers` try other decoder sizes of the banded design;
    // `--decoder-layers 2,1` measures each in the same run.
    let defaults = TransformerConfig::new(2);
    let layer_counts: Vec<usize> = text_arg("--decoder-layers")
        .map(|v| v.split(',').filter_map(|n| n.trim().parse().ok()).collect())
        .filter(|v: &Vec<usize>| !v.is_empty())
        .unwrap_or_else(|| vec![defaults.decoder_layers]);
    let kernels: Vec<TrainKernel> = text_arg("--banded-kernels")
        .unwrap_or_else(|| "fused,burn".into())
        .split(',')
        .filter_map(|k| match k.trim() {
            "fused" => Some(TrainKernel::Fused),
            "burn" => Some(TrainKernel::Burn),
            _ => None,
        })
        .collect();
    let banded: Vec<(String, Architecture, TrainKernel)> = layer_counts
        .iter()
        .flat_map(|&layers| kernels.iter().map(move |&k| (layers, k)))
        .map(|(layers, kernel)| {
            let cfg = defaults
                .clone()
                .with_design(Some(TransformerDesign::Banded))
                .with_decoder_queries(arg("--queries", defaults.decoder_queries))
                .with_decoder_layers(layers);
            let suffix = match kernel {
                TrainKernel::Fused => "",
                TrainKernel::Burn => "-burn",
            };
            (
                format!("banded-{layers}dec{suffix}"),
                Architecture::Transformer(cfg),
                kernel,
            )
        })
        .collect();
    for (name, arch, _) in &banded {
        println!("{name}: {arch:?}");
    }
    let old = Architecture::Transformer(TransformerConfig::new(2));

    // Per step at the TCN's shape.
    let base = TrainConfig::new();
    let capped = base
        .clone()
        .with_max_epochs(reps + 1)
        .with_patience(reps + 1)
        .with_max_steps_per_epoch(Some(steps));
    println!(
        "per step at batch {} × ({} + {}):",
        base.batch_size,
        tcn.input_window() - 1,
        base.crop_len
    );
    let (tcn_step, tcn_min, _, _) = seconds_per_step(&tcn, &features, &fit, &capped, 1)?;
    println!(
        "  tcn          {:8.1} ms median, {:8.1} min",
        tcn_step * 1e3,
        tcn_min * 1e3
    );
    let mut banded_steps = Vec::new();
    for (name, arch, kernel) in &banded {
        let cfg = capped.clone().with_kernel(Some(*kernel));
        let (step, min, _, _) = seconds_per_step(arch, &features, &fit, &cfg, 1)?;
        println!(
            "  {name:<12} {:8.1} ms median, {:8.1} min; {name} / tcn = {:.2} (min {:.2})",
            step * 1e3,
            min * 1e3,
            step / tcn_step,
            min / tcn_min
        );
        banded_steps.push(step);
    }
    let old_step = if old_steps > 0 {
        let cfg = base
            .clone()
            .with_max_epochs(1)
            .with_max_steps_per_epoch(Some(old_steps));
        let (s, _, _, _) = seconds_per_step(&old, &features, &fit, &cfg, 0)?;
        println!(
            "  per-window   {:8.1} ms ({old_steps} steps, no warm-up); per-window / tcn = {:.1}",
            s * 1e3,
            s / tcn_step,
        );
        s
    } else {
        f64::NAN
    };
    let ratios = |xs: &[f64], base: f64| -> String {
        banded
            .iter()
            .zip(xs)
            .map(|((name, _, _), x)| format!("{name}_s={x:.4} {name}_over_tcn={:.3}", x / base))
            .collect::<Vec<_>>()
            .join(" ")
    };
    println!(
        "RESULT step tcn_s={tcn_step:.6} {} window_s={old_step:.6} window_over_tcn={:.3}",
        ratios(&banded_steps, tcn_step),
        old_step / tcn_step
    );

    if arg("--epochs", 1) == 0 {
        println!("load average at the end: {}", load_average());
        return Ok(());
    }
    // Per epoch at each design's default shape, no validation.
    println!("per epoch (no validation):");
    let one = base.clone().with_max_epochs(1);
    let t0 = Instant::now();
    let (_, _, tcn_steps, s) = seconds_per_step(&tcn, &features, &fit, &one, 0)?;
    let tcn_epoch = s[0];
    println!(
        "  tcn          {tcn_epoch:8.2} s, {tcn_steps} steps of 32 × 512 ({:.2} s with the call)",
        t0.elapsed().as_secs_f64()
    );
    let mut banded_epochs = Vec::new();
    for (name, arch, kernel) in &banded {
        let cfg = one.clone().with_kernel(Some(*kernel));
        let (_, _, n, s) = seconds_per_step(arch, &features, &fit, &cfg, 0)?;
        println!(
            "  {name:<12} {:8.2} s, {n} steps of 32 × 512; {name} / tcn = {:.2}",
            s[0],
            s[0] / tcn_epoch
        );
        banded_epochs.push(s[0]);
    }
    let old_epoch = if old_epoch_steps > 0 {
        let small = TrainConfig::transformer();
        let cfg = small
            .clone()
            .with_max_epochs(1)
            .with_max_steps_per_epoch(Some(old_epoch_steps));
        let (per_step, _, done, _) = seconds_per_step(&old, &features, &fit, &cfg, 0)?;
        let full = epoch_steps(&fit, 56, small.crop_len, small.batch_size);
        let epoch = per_step * full as f64;
        println!(
            "  per-window   {epoch:8.2} s extrapolated: {done} steps of {} × {} at {:.1} ms, × \
             {full} steps in a whole epoch; per-window / tcn = {:.1}",
            small.batch_size,
            small.crop_len,
            per_step * 1e3,
            epoch / tcn_epoch,
        );
        epoch
    } else {
        f64::NAN
    };
    println!(
        "RESULT epoch tcn_s={tcn_epoch:.4} {} window_s={old_epoch:.4} window_over_tcn={:.3}",
        ratios(&banded_epochs, tcn_epoch),
        old_epoch / tcn_epoch,
    );
    println!("load average at the end: {}", load_average());
    Ok(())
}
