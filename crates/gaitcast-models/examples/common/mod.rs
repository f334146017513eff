//! What the timing examples (`bench`, `tch_bench`, `transformer_cost`, `banded_profile`)
//! share: their command-line numbers, the load average they print, the per-step measurement of
//! a training and the FLOP count of a TCN step, so all report the same quantities.
//!
//! Each example compiles this module on its own and uses a part of it.
#![allow(dead_code)]

use gaitcast_models::{Architecture, TcnConfig, TrainConfig, Training};

/// The value after `name` on the command line.
pub fn text_arg(name: &str) -> Option<String> {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .cloned()
}

/// The number after `name` on the command line, `default` when absent or not a number.
pub fn arg(name: &str, default: usize) -> usize {
    text_arg(name)
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// The 1-, 5- and 15-minute load averages, as the examples print them first and last.
pub fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "unknown".into())
}

/// The median of `v` (NaN when empty).
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// Per-step seconds (median, min) of the epochs after the warm-up, the steps of the last
/// epoch, and the seconds of every epoch.
pub type Timing = (f64, f64, usize, Vec<f64>);

/// [`Timing`] of a training of `arch` under `cfg` (no validation) whose first `warmup` epochs
/// are not counted per step.
pub fn seconds_per_step(
    arch: &Architecture,
    features: &[String],
    fit: &[&gaitcast_data::Sequence],
    cfg: &TrainConfig,
    warmup: usize,
) -> Result<Timing, Box<dyn std::error::Error>> {
    let mut per_step = Vec::new();
    let mut seconds = Vec::new();
    let mut steps = 0;
    let cfg = cfg.clone().with_val_auroc(false);
    Training::new(arch, features, fit, &[], &cfg)
        .progress(&mut |e| {
            if e.epoch > warmup && e.steps > 0 {
                per_step.push(e.seconds / e.steps as f64);
            }
            seconds.push(e.seconds);
            steps = e.steps;
        })
        .run()?;
    let min = per_step.iter().copied().fold(f64::INFINITY, f64::min);
    Ok((median(per_step), min, steps, seconds))
}

/// Floating-point operations of one TCN training step at `batch × (M + crop)`: forward
/// `2·MAC` (every convolution over all M + crop steps, the head over the crop's steps),
/// backward twice that.
pub fn step_gflop(tcn: &TcnConfig, batch: usize, crop: usize) -> f64 {
    let rows = (batch * (tcn.receptive_field() - 1 + crop)) as f64;
    let mut conv_mac = 0usize;
    let mut c_in = tcn.n_features;
    for &c in &tcn.channels {
        conv_mac += tcn.kernel_size * c_in * c + tcn.kernel_size * c * c;
        if c != c_in {
            conv_mac += c_in * c;
        }
        c_in = c;
    }
    let head_mac = c_in * (2 * tcn.target_half + 1) * tcn.n_classes;
    let forward = 2.0 * (rows * conv_mac as f64 + (batch * crop) as f64 * head_mac as f64);
    3.0 * forward / 1e9
}
