//! The TCN's training step on LibTorch (feature `tch`) beside the burn-flex kernels, in one
//! process, at the default `TrainConfig` shape (batch 32 × crops of 56 + 512 samples) on the
//! synthetic protocol — the measurement of the `bench` example's `--parts steps`, for the
//! LibTorch backend. Built only with the feature; `bench/tch.sh --bench` and `bench/run.sh
//! --tch` build and run it:
//!
//! ```text
//! export LIBTORCH_USE_PYTORCH=1 LD_LIBRARY_PATH="$(python3 -c 'import torch, os; print(os.path.dirname(torch.__file__))')/lib"
//! cargo build --workspace --features gaitcast-models/tch --example tch_bench
//! OMP_NUM_THREADS=2 RAYON_NUM_THREADS=2 $CARGO_TARGET_DIR/debug/examples/tch_bench [--steps 10 --reps 3 --backends fused,burn,libtorch]
//! ```
//!
//! Backends, timed back to back in the order given: `fused` (burn-flex, `TrainKernel::Fused`,
//! the default), `burn` (burn-flex through burn's autodiff, `TrainKernel::Burn`) and `libtorch`
//! (burn's autodiff over burn's `LibTorch` backend on libtorch's CPU device; the fused kernel is
//! burn-flex's, so a TCN on LibTorch always trains through burn). Per backend: the median and
//! the minimum over `--reps` epochs of `--steps` steps, after one warm-up epoch, and one full
//! epoch of the protocol without validation. Prints `RESULT gaitcast tcn|tcn-burn|tcn-libtorch
//! step_s=… step_min_s=… steps_per_epoch=… epoch_s=… gflop_per_step=…` lines (the `bench`
//! example's format) and each backend's ratio to the first. libtorch's threads follow
//! `OMP_NUM_THREADS`, burn-flex's `RAYON_NUM_THREADS`.
//!
//! Prints numbers only; nothing here is asserted (`tests/tch.rs` checks behaviour).

use std::time::Instant;

use gaitcast_data::synth::{SynthConfig, generate};
use gaitcast_models::{Architecture, ComputeDevice, TcnConfig, TrainConfig, TrainKernel};

mod common;
use common::{seconds_per_step, step_gflop, text_arg};

fn number(name: &str, default: usize) -> Result<usize, String> {
    match text_arg(name) {
        None => Ok(default),
        Some(v) => v
            .parse()
            .map_err(|_| format!("{name}: expected a number, got {v:?}")),
    }
}

/// `(label in RESULT lines, device, kernel)` of a `--backends` name.
fn backend(name: &str) -> Result<(&'static str, ComputeDevice, TrainKernel), String> {
    match name {
        "fused" => Ok(("tcn", ComputeDevice::Flex, TrainKernel::Fused)),
        "burn" => Ok(("tcn-burn", ComputeDevice::Flex, TrainKernel::Burn)),
        "libtorch" => Ok((
            "tcn-libtorch",
            ComputeDevice::LibTorchCpu,
            TrainKernel::Burn,
        )),
        other => Err(format!(
            "--backends: unknown backend {other:?} (fused, burn, libtorch)"
        )),
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let steps = number("--steps", 10)?;
    let reps = number("--reps", 3)?;
    if steps == 0 || reps == 0 {
        return Err("--steps and --reps must be positive".into());
    }
    let backends = text_arg("--backends").unwrap_or_else(|| "fused,burn,libtorch".into());
    let backends = backends
        .split(',')
        .map(backend)
        .collect::<Result<Vec<_>, _>>()?;
    let env = |k: &str| std::env::var(k).unwrap_or_else(|_| "unset".into());
    let features = vec![
        "left_thigh_angle".to_string(),
        "right_thigh_angle".to_string(),
    ];
    // The `bench` example's synthetic protocol: five users, u01 held out (unused here).
    let seqs = generate(&SynthConfig {
        users: 5,
        seed: 0,
        rate_hz: 30.0,
    })?;
    let fit: Vec<_> = seqs.iter().filter(|s| s.user.as_str() != "u01").collect();
    let tcn = TcnConfig::new(2);
    let arch = Architecture::Tcn(tcn.clone());
    let base = TrainConfig::new();
    let gflop = step_gflop(&tcn, base.batch_size, base.crop_len);
    println!(
        "training steps at the default shape: batch {} × ({} + {}) samples on {} sequences; \
         RAYON_NUM_THREADS {}, OMP_NUM_THREADS {}",
        base.batch_size,
        tcn.receptive_field() - 1,
        base.crop_len,
        fit.len(),
        env("RAYON_NUM_THREADS"),
        env("OMP_NUM_THREADS")
    );
    let capped = base
        .clone()
        .with_max_epochs(reps + 1)
        .with_patience(reps + 1)
        .with_max_steps_per_epoch(Some(steps));
    let mut first: Option<(&str, f64, f64)> = None;
    for (label, device, kernel) in backends {
        let cfg = capped.clone().with_device(device).with_kernel(Some(kernel));
        let (step, min, _, _) = seconds_per_step(&arch, &features, &fit, &cfg, 1)?;
        let t0 = Instant::now();
        let one = base
            .clone()
            .with_max_epochs(1)
            .with_device(device)
            .with_kernel(Some(kernel));
        let (_, _, epoch_steps, _) = seconds_per_step(&arch, &features, &fit, &one, 0)?;
        let epoch_s = t0.elapsed().as_secs_f64();
        println!(
            "  {label} ({device:?}, {:?}): {:.1} ms/step median, {:.1} min ({reps} epochs of \
             {steps} steps after one warm-up epoch), {:.1} GFLOP/s at the min; one full epoch \
             without validation: {epoch_steps} steps in {epoch_s:.2} s",
            cfg.effective_kernel(),
            step * 1e3,
            min * 1e3,
            gflop / min
        );
        println!(
            "RESULT gaitcast {label} step_s={step:.6} step_min_s={min:.6} \
             steps_per_epoch={epoch_steps} epoch_s={epoch_s:.4} gflop_per_step={gflop:.4}"
        );
        match first {
            None => first = Some((label, step, min)),
            Some((base_label, base_step, base_min)) => println!(
                "RATIO {label} / {base_label}: {:.2} per step (median), {:.2} (min)",
                step / base_step,
                min / base_min
            ),
        }
    }
    Ok(())
}
