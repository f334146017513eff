//! What the timing examples (`bench`, `tch_bench`) share: the per-step measurement of a
//! training and the FLOP count of a TCN step, so both report the same quantity.

use gaitcast_models::{Architecture, TcnConfig, TrainConfig, train_with_progress};

/// The median of `v` (NaN when empty).
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// Seconds per optimiser step of `arch` under `cfg` (no validation): `warmup` epochs first,
/// then the median and the minimum over the remaining epochs of seconds / steps. Returns them
/// with the steps of one epoch.
pub fn seconds_per_step(
    arch: &Architecture,
    features: &[String],
    fit: &[&gaitcast_data::Sequence],
    cfg: &TrainConfig,
    warmup: usize,
) -> Result<(f64, f64, usize), Box<dyn std::error::Error>> {
    let mut per_step = Vec::new();
    let mut steps = 0;
    let cfg = cfg.clone().with_val_auroc(false);
    train_with_progress(arch, features, fit, &[], &cfg, &mut |e| {
        if e.epoch > warmup && e.steps > 0 {
            per_step.push(e.seconds / e.steps as f64);
        }
        steps = e.steps;
    })?;
    let min = per_step.iter().copied().fold(f64::INFINITY, f64::min);
    Ok((median(per_step), min, steps))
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
