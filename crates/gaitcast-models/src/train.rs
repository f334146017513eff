//! Training: cross-entropy over the whole target window, on long crops, with AdamW and early
//! stopping on held-out users.
//!
//! - **Loss.** Every step of a crop contributes every offset of its target window that has a
//!   target (see [`crate::batch`]); the loss is the mean cross-entropy over those
//!   (step, offset) pairs. Offsets without a target (outside the sequence, excluded samples)
//!   are ignored.
//! - **Data.** Each epoch covers every training sequence once in crops of `crop_len` scored
//!   steps (plus M steps of history), shuffled and batched `batch_size` at a time. The first
//!   crop of a sequence starts at the sequence start; later crops start at a random phase.
//! - **Normalisation.** Per-feature mean and standard deviation of the training sequences (never
//!   the validation users) are stored with the model.
//! - **Early stopping.** After every epoch the validation loss (and, cheaply, the one-vs-rest
//!   AUROC at offset 0) is computed on the validation sequences; training stops after
//!   `patience` epochs without an improvement of at least `min_delta`, and the best epoch's
//!   weights are returned. [`split_validation`] holds users out with
//!   [`gaitcast_data::folds::hold_out`].
//! - **Reproducibility.** Initialisation, crop phases, shuffling, augmentation and dropout all
//!   draw from one [`ChaCha8Rng`](rand_chacha::ChaCha8Rng) seeded by `seed`: the same seed and
//!   data give the same log (up to `seconds`) and the same weights.
//!
//! ```no_run
//! # fn main() -> Result<(), gaitcast_models::ModelError> {
//! use gaitcast_models::{Architecture, TcnConfig, TrainConfig, split_validation, train};
//! let seqs = gaitcast_data::synth::generate(&Default::default()).expect("synthetic data");
//! let all: Vec<_> = seqs.iter().collect();
//! let (fit, val) = split_validation("synthetic", &all, 1, 0)?;
//! let features = vec!["left_thigh_angle".to_string(), "right_thigh_angle".to_string()];
//! let arch = Architecture::Tcn(TcnConfig::new(features.len()));
//! let outcome = train(&arch, &features, &fit, &val, &TrainConfig::new())?;
//! println!("best epoch {:?}", outcome.log.best_epoch);
//! let probs = outcome.model.predict_sequence(&seqs[0])?; // [t][121][3]
//! # let _ = probs; Ok(()) }
//! ```

use std::time::Instant;

use burn::grad_clipping::GradientClippingConfig;
use burn::optim::{AdamWConfig, GradientsParams};
use burn::prelude::*;
use gaitcast_data::folds::{UserKey, hold_out};
use gaitcast_data::window::TargetWindow;
use gaitcast_data::{Class, Sequence};
use rand::SeedableRng;
use serde::{Deserialize, Serialize};

use crate::batch::{
    AugmentConfig, Batch, CropShape, Prepared, batches, make_batch, plan_crops, prepare,
};
use crate::error::{ModelError, Result};
use crate::init::ModelRng;
use crate::loss::window_cross_entropy;
use crate::model::{Architecture, ModelMeta, Network, TrainedModel};
use crate::net::SequenceNet;
use crate::norm::Normalization;

/// Where tensors live. The default build knows only burn-flex (pure Rust, CPU); the `tch`
/// feature adds LibTorch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ComputeDevice {
    #[default]
    Flex,
    /// LibTorch on the CPU (feature `tch`).
    #[cfg(feature = "tch")]
    LibTorchCpu,
    /// LibTorch on CUDA device `n` (feature `tch`).
    #[cfg(feature = "tch")]
    LibTorchCuda(usize),
}

impl ComputeDevice {
    /// The burn device, without autodiff.
    #[allow(deprecated)] // burn 0.22 marks its LibTorch devices deprecated; the feature is opt-in.
    pub fn device(&self) -> Device {
        match self {
            ComputeDevice::Flex => Device::flex(),
            #[cfg(feature = "tch")]
            ComputeDevice::LibTorchCpu => Device::libtorch(),
            #[cfg(feature = "tch")]
            ComputeDevice::LibTorchCuda(i) => Device::libtorch_cuda(*i),
        }
    }
}

/// How to train. Defaults suit the TCN; see [`TrainConfig::transformer`].
#[derive(Config, Debug, PartialEq)]
pub struct TrainConfig {
    /// Upper bound on epochs.
    #[config(default = 30)]
    pub max_epochs: usize,
    /// Stop after this many epochs without a validation improvement.
    #[config(default = 5)]
    pub patience: usize,
    /// The improvement of the validation loss that resets the patience.
    #[config(default = 0.0)]
    pub min_delta: f64,
    #[config(default = 1e-3)]
    pub lr: f64,
    /// AdamW's decoupled weight decay.
    #[config(default = 1e-2)]
    pub weight_decay: f64,
    /// Clip each parameter's gradient to this L2 norm (off when absent).
    #[config(default = "None")]
    pub grad_clip_norm: Option<f64>,
    /// Crops per optimiser step.
    #[config(default = 32)]
    pub batch_size: usize,
    /// Steps scored per crop (each crop also feeds M steps of history).
    #[config(default = 512)]
    pub crop_len: usize,
    /// Cap on optimiser steps per epoch (all crops when absent).
    #[config(default = "None")]
    pub max_steps_per_epoch: Option<usize>,
    #[config(default = "AugmentConfig::new()")]
    pub augment: AugmentConfig,
    /// Compute the validation AUROC at offset 0 after each epoch.
    #[config(default = true)]
    pub val_auroc: bool,
    #[config(default = 0)]
    pub seed: u64,
    #[config(default = "ComputeDevice::Flex")]
    pub device: ComputeDevice,
}

impl TrainConfig {
    /// Defaults for the Transformer, which encodes one window per step: short crops, small
    /// batches.
    pub fn transformer() -> Self {
        Self::new().with_crop_len(64).with_batch_size(8)
    }

    pub fn check(&self) -> Result<()> {
        let bad = |m: &str| Err(ModelError::Config(format!("training: {m}")));
        if self.max_epochs == 0 || self.batch_size == 0 || self.crop_len == 0 {
            return bad("max_epochs, batch_size and crop_len must be positive");
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return bad("the learning rate must be positive");
        }
        if !(self.weight_decay.is_finite() && self.weight_decay >= 0.0) {
            return bad("the weight decay must be >= 0");
        }
        if self
            .grad_clip_norm
            .is_some_and(|g| !(g.is_finite() && g > 0.0))
        {
            return bad("the gradient clipping norm must be positive");
        }
        if self.max_steps_per_epoch == Some(0) {
            return bad("max_steps_per_epoch must be positive");
        }
        self.augment.check()
    }
}

/// One line of the training log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochLog {
    /// 1-based.
    pub epoch: usize,
    /// Mean cross-entropy per (step, offset) target over the epoch's batches.
    pub train_loss: f64,
    /// The same on the validation sequences (no dropout, no augmentation).
    pub val_loss: Option<f64>,
    /// One-vs-rest macro AUROC at offset 0 on the validation sequences.
    pub val_auroc0: Option<f64>,
    /// Wall-clock seconds of the epoch, validation included.
    pub seconds: f64,
    /// Optimiser steps taken.
    pub steps: usize,
    /// Whether this epoch is the best so far (its weights are kept).
    pub best: bool,
}

/// The log of a training run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainLog {
    pub epochs: Vec<EpochLog>,
    /// The epoch whose weights were returned.
    pub best_epoch: Option<usize>,
    pub stopped_early: bool,
}

/// How a model was trained, stored with it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingSummary {
    pub config: TrainConfig,
    pub train_sequences: usize,
    pub val_sequences: usize,
    pub train_users: Vec<String>,
    pub val_users: Vec<String>,
    pub epochs_run: usize,
    pub best_epoch: Option<usize>,
    pub best_val_loss: Option<f64>,
    pub best_val_auroc0: Option<f64>,
}

/// A trained model and its log.
#[derive(Debug, Clone)]
pub struct TrainOutcome {
    pub model: TrainedModel,
    pub log: TrainLog,
}

/// Splits sequences by user: `count` users of `dataset` (drawn by `seed`) for validation.
pub fn split_validation<'a>(
    dataset: &str,
    seqs: &[&'a Sequence],
    count: usize,
    seed: u64,
) -> Result<(Vec<&'a Sequence>, Vec<&'a Sequence>)> {
    let mut users: Vec<UserKey> = seqs
        .iter()
        .map(|s| UserKey::new(dataset, s.user.clone()))
        .collect();
    users.sort();
    users.dedup();
    let (_, val) = hold_out(&users, count, seed)?;
    let (v, t): (Vec<&Sequence>, Vec<&Sequence>) = seqs
        .iter()
        .copied()
        .partition(|s| val.iter().any(|u| u.user == s.user));
    Ok((t, v))
}

/// Trains a network of `arch` on `train` (early stopping on `val`, which may be empty).
pub fn train(
    arch: &Architecture,
    features: &[String],
    train: &[&Sequence],
    val: &[&Sequence],
    cfg: &TrainConfig,
) -> Result<TrainOutcome> {
    train_with_progress(arch, features, train, val, cfg, &mut |_| {})
}

/// [`train`], calling `progress` after every epoch.
pub fn train_with_progress(
    arch: &Architecture,
    features: &[String],
    train: &[&Sequence],
    val: &[&Sequence],
    cfg: &TrainConfig,
    progress: &mut dyn FnMut(&EpochLog),
) -> Result<TrainOutcome> {
    cfg.check()?;
    arch.check()?;
    if features.len() != arch.n_features() {
        return Err(ModelError::Config(format!(
            "the {} is configured for {} features but {} are named",
            arch.name(),
            arch.n_features(),
            features.len()
        )));
    }
    if arch.n_classes() != Class::ALL.len() {
        return Err(ModelError::Config(format!(
            "the data has {} classes, the {} {}",
            Class::ALL.len(),
            arch.name(),
            arch.n_classes()
        )));
    }
    if train.is_empty() {
        return Err(ModelError::Training("no training sequences".into()));
    }
    let rate_hz = train[0].rate_hz;
    if let Some(s) = train.iter().chain(val).find(|s| s.rate_hz != rate_hz) {
        return Err(ModelError::Input(format!(
            "sequence {} is sampled at {} Hz, the others at {rate_hz} Hz",
            s.id, s.rate_hz
        )));
    }
    let window = TargetWindow::new(arch.target_half());
    let normalization = Normalization::fit(train, features)?;
    let ctx = Context {
        cfg,
        window,
        norm: &normalization,
        train: prepare(train, features, window)?,
        val: prepare(val, features, window)?,
        is_angle: features.iter().map(|f| f.contains("angle")).collect(),
    };
    if ctx.train.iter().all(|s| s.targets.iter().all(|&c| c < 0)) {
        return Err(ModelError::Training(
            "the training sequences have no labelled samples".into(),
        ));
    }
    let device = cfg.device.device();
    let train_device = device.clone().autodiff();
    let mut rng = ModelRng::seed_from_u64(cfg.seed);
    let (network, log) = match arch.init(&train_device, &mut rng)? {
        Network::Tcn(net) => {
            let (net, log) = fit(net, &ctx, &mut rng, progress)?;
            (Network::Tcn(net), log)
        }
        Network::Transformer(net) => {
            let (net, log) = fit(net, &ctx, &mut rng, progress)?;
            (Network::Transformer(net), log)
        }
    };
    let best = log
        .best_epoch
        .and_then(|e| log.epochs.iter().find(|l| l.epoch == e));
    let users = |seqs: &[&Sequence]| {
        let mut u: Vec<String> = seqs.iter().map(|s| s.user.to_string()).collect();
        u.sort();
        u.dedup();
        u
    };
    let summary = TrainingSummary {
        config: cfg.clone(),
        train_sequences: train.len(),
        val_sequences: val.len(),
        train_users: users(train),
        val_users: users(val),
        epochs_run: log.epochs.len(),
        best_epoch: log.best_epoch,
        best_val_loss: best.and_then(|l| l.val_loss),
        best_val_auroc0: best.and_then(|l| l.val_auroc0),
    };
    let meta = ModelMeta {
        architecture: arch.clone(),
        features: features.to_vec(),
        classes: Class::ALL.to_vec(),
        rate_hz,
        normalization,
        training: Some(summary),
    };
    Ok(TrainOutcome {
        model: TrainedModel::new(meta, network, device)?,
        log,
    })
}

/// Everything an epoch reads.
struct Context<'a> {
    cfg: &'a TrainConfig,
    window: TargetWindow,
    norm: &'a Normalization,
    train: Vec<Prepared>,
    val: Vec<Prepared>,
    is_angle: Vec<bool>,
}

fn input_tensor(batch: &Batch, device: &Device) -> Tensor<3> {
    Tensor::<3>::from_data(
        TensorData::new(
            batch.x.clone(),
            [batch.size, batch.features, batch.input_len],
        ),
        device,
    )
}

fn read_f32<const D: usize>(t: Tensor<D>) -> Result<Vec<f32>> {
    t.into_data()
        .try_to_vec::<f32>()
        .map_err(|e| ModelError::Training(format!("reading logits: {e:?}")))
}

/// The training loop over a network on the autodiff device; returns the best epoch's network
/// on the plain device.
fn fit<N>(
    mut net: N,
    ctx: &Context<'_>,
    rng: &mut ModelRng,
    progress: &mut dyn FnMut(&EpochLog),
) -> Result<(N, TrainLog)>
where
    N: SequenceNet,
{
    let cfg = ctx.cfg;
    let classes = net.n_classes();
    let shape = CropShape {
        history: net.input_window() - 1,
        len: cfg.crop_len,
    };
    let device = net
        .devices()
        .first()
        .cloned()
        .ok_or_else(|| ModelError::Training("the network has no device".into()))?;
    let mut optim = AdamWConfig::new()
        .with_weight_decay(cfg.weight_decay as f32)
        .with_grad_clipping(
            cfg.grad_clip_norm
                .map(|g| GradientClippingConfig::Norm(g as f32)),
        )
        .init();
    let val_batches: Vec<Vec<_>> = batches(plan_crops(&ctx.val, shape, None), cfg.batch_size, None);
    let mut log = TrainLog {
        epochs: Vec::new(),
        best_epoch: None,
        stopped_early: false,
    };
    let mut best: Option<(f64, N)> = None;
    let mut since_best = 0usize;
    for epoch in 1..=cfg.max_epochs {
        let started = Instant::now();
        let crops = plan_crops(&ctx.train, shape, Some(rng));
        let mut groups = batches(crops, cfg.batch_size, Some(rng));
        if let Some(max) = cfg.max_steps_per_epoch {
            groups.truncate(max);
        }
        let (mut loss_sum, mut target_sum, mut steps) = (0f64, 0usize, 0usize);
        for group in &groups {
            let batch = make_batch(
                &ctx.train,
                group,
                shape,
                ctx.window,
                classes,
                ctx.norm,
                Some((&cfg.augment, &ctx.is_angle, rng)),
            );
            if batch.count == 0 {
                continue;
            }
            let x = input_tensor(&batch, &device);
            let logits = net.forward_tail(x, batch.skip, Some(rng));
            let shape = logits.dims();
            if shape != [batch.size, batch.output_len, ctx.window.len(), classes] {
                return Err(ModelError::Training(format!(
                    "the network returned logits of shape {shape:?} for a batch of {} × {} steps",
                    batch.size, batch.output_len
                )));
            }
            // The loss and its gradient in plain Rust, fed back through `Σ logits · g`.
            let loss =
                window_cross_entropy(&read_f32(logits.clone())?, &batch.targets, classes, true);
            let value = loss.mean();
            if !value.is_finite() {
                return Err(ModelError::Training(format!(
                    "the loss became {value} in epoch {epoch}, step {}",
                    steps + 1
                )));
            }
            let g = loss.grad.unwrap_or_default();
            let g = Tensor::<4>::from_data(TensorData::new(g, shape), &device);
            let surrogate = (logits * g).sum();
            let grads = GradientsParams::from_grads(surrogate.backward(), &net);
            net = optim.step(cfg.lr, net, grads);
            loss_sum += value * batch.count as f64;
            target_sum += batch.count;
            steps += 1;
        }
        if target_sum == 0 {
            return Err(ModelError::Training(format!(
                "epoch {epoch} had no targets to train on"
            )));
        }
        let eval_net = net.valid();
        let (val_loss, val_auroc0) = if val_batches.is_empty() {
            (None, None)
        } else {
            evaluate(&eval_net, ctx, shape, &val_batches, classes)?
        };
        // Lower validation loss is better; without validation the last epoch is the best.
        let improved = match (val_loss, &best) {
            (None, _) => true,
            (Some(_), None) => true,
            (Some(v), Some((b, _))) => v < b - cfg.min_delta,
        };
        if improved {
            best = Some((val_loss.unwrap_or(f64::NEG_INFINITY), eval_net));
            log.best_epoch = Some(epoch);
            since_best = 0;
        } else {
            since_best += 1;
        }
        let entry = EpochLog {
            epoch,
            train_loss: loss_sum / target_sum as f64,
            val_loss,
            val_auroc0,
            seconds: started.elapsed().as_secs_f64(),
            steps,
            best: improved,
        };
        progress(&entry);
        log.epochs.push(entry);
        if val_loss.is_some() && since_best >= cfg.patience && epoch < cfg.max_epochs {
            log.stopped_early = true;
            break;
        }
    }
    let (_, net) = best.ok_or_else(|| ModelError::Training("no epoch finished".into()))?;
    Ok((net, log))
}

/// Validation loss and AUROC at offset 0 of `net` (plain device) over `groups`.
fn evaluate<N: SequenceNet>(
    net: &N,
    ctx: &Context<'_>,
    shape: CropShape,
    groups: &[Vec<crate::batch::Crop>],
    classes: usize,
) -> Result<(Option<f64>, Option<f64>)> {
    let device = net
        .devices()
        .first()
        .cloned()
        .ok_or_else(|| ModelError::Training("the network has no device".into()))?;
    let (mut loss_sum, mut count) = (0f64, 0usize);
    let mut probs0: Vec<f32> = Vec::new();
    let mut labels0: Vec<usize> = Vec::new();
    let half = ctx.window.half;
    for group in groups {
        let batch = make_batch(&ctx.val, group, shape, ctx.window, classes, ctx.norm, None);
        if batch.count == 0 {
            continue;
        }
        let logits = net.forward_tail(input_tensor(&batch, &device), batch.skip, None);
        let shape = logits.dims();
        let z = read_f32(logits)?;
        if ctx.cfg.val_auroc {
            let [b, t, w, c] = shape;
            for step in 0..b * t {
                let label = batch.targets[step * w + half];
                if label < 0 {
                    continue;
                }
                let row = &z[(step * w + half) * c..][..c];
                let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                let total: f32 = row.iter().map(|&v| (v - max).exp()).sum();
                probs0.extend(row.iter().map(|&v| (v - max).exp() / total));
                labels0.push(label as usize);
            }
        }
        let loss = window_cross_entropy(&z, &batch.targets, classes, false);
        loss_sum += loss.sum;
        count += loss.count;
    }
    if count == 0 {
        return Ok((None, None));
    }
    let auroc = if labels0.is_empty() {
        None
    } else {
        gaitcast_eval::ovr_macro_auroc(&probs0, classes, &labels0)
            .ok()
            .map(|a| a.macro_auroc)
    };
    Ok((Some(loss_sum / count as f64), auroc))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::loss::target_window_loss;
    use crate::tcn::TcnConfig;
    use crate::testutil::{features, toy_sequence};
    use crate::transformer::TransformerConfig;

    fn toy_data() -> (Vec<Sequence>, Vec<Sequence>) {
        let train = (0..4)
            .map(|i| toy_sequence(&format!("t{i}"), &format!("u{}", i % 2), 400, i))
            .collect();
        let val = vec![toy_sequence("v", "u9", 300, 99)];
        (train, val)
    }

    fn small_tcn() -> Architecture {
        Architecture::Tcn(
            TcnConfig::new(2)
                .with_channels(vec![8, 8, 8])
                .with_target_half(5),
        )
    }

    fn quick() -> TrainConfig {
        TrainConfig::new()
            .with_crop_len(64)
            .with_batch_size(4)
            .with_lr(1e-2)
            .with_max_epochs(6)
            .with_patience(100)
    }

    fn refs(s: &[Sequence]) -> Vec<&Sequence> {
        s.iter().collect()
    }

    #[test]
    fn loss_falls_on_a_small_synthetic_problem() {
        let (train_seqs, val_seqs) = toy_data();
        let out = train(
            &small_tcn(),
            &features(),
            &refs(&train_seqs),
            &refs(&val_seqs),
            &quick(),
        )
        .expect("trains");
        let log = &out.log;
        assert_eq!(log.epochs.len(), 6);
        let first = &log.epochs[0];
        let last = &log.epochs[5];
        assert!(
            first.train_loss < 1.3,
            "starts near ln 3: {}",
            first.train_loss
        );
        assert!(
            last.train_loss < 0.8 * first.train_loss,
            "train loss {} → {}",
            first.train_loss,
            last.train_loss
        );
        let best = log
            .epochs
            .iter()
            .filter_map(|e| e.val_loss)
            .fold(f64::INFINITY, f64::min);
        assert!(best < first.val_loss.expect("validation"));
        let auroc = last.val_auroc0.expect("AUROC at offset 0");
        assert!(auroc > 0.6, "val AUROC {auroc}");
        // The summary and the normalisation come from the training users only.
        let summary = out.model.meta.training.as_ref().expect("summary");
        assert_eq!(summary.train_users, vec!["u0", "u1"]);
        assert_eq!(summary.val_users, vec!["u9"]);
        let norm = Normalization::fit(&refs(&train_seqs), &features()).expect("fits");
        assert_eq!(out.model.meta.normalization, norm);
        let probs = out.model.predict_sequence(&val_seqs[0]).expect("predicts");
        assert_eq!(probs.len(), 300 * 11 * 3);
        // The artifact keeps the training summary too.
        let dir = tempfile::tempdir().expect("temp dir");
        out.model.save(dir.path()).expect("saves");
        let loaded = TrainedModel::load(dir.path()).expect("loads");
        assert_eq!(loaded.meta, out.model.meta);
        assert_eq!(
            loaded.predict_sequence(&val_seqs[0]).expect("predicts"),
            probs
        );
    }

    #[test]
    fn training_is_deterministic_for_a_seed() {
        let (train_seqs, val_seqs) = toy_data();
        let cfg = quick().with_max_epochs(2).with_augment(
            AugmentConfig::new()
                .with_angle_offset_deg(5.0)
                .with_gain(0.1),
        );
        let run = |seed: u64| {
            let out = train(
                &small_tcn(),
                &features(),
                &refs(&train_seqs),
                &refs(&val_seqs),
                &cfg.clone().with_seed(seed),
            )
            .expect("trains");
            let losses: Vec<(f64, Option<f64>)> = out
                .log
                .epochs
                .iter()
                .map(|e| (e.train_loss, e.val_loss))
                .collect();
            (
                losses,
                out.model.predict_sequence(&val_seqs[0]).expect("predicts"),
            )
        };
        let a = run(3);
        assert_eq!(a, run(3));
        assert_ne!(a.0, run(4).0);
    }

    /// Prints a fingerprint of a short training run, to compare across processes and thread
    /// counts: `RAYON_NUM_THREADS=1 cargo test -p gaitcast-models fingerprint -- --ignored
    /// --nocapture`, then with 2.
    #[test]
    #[ignore]
    fn training_fingerprint() {
        let (train_seqs, val_seqs) = toy_data();
        let out = train(
            &small_tcn(),
            &features(),
            &refs(&train_seqs),
            &refs(&val_seqs),
            &quick().with_max_epochs(2),
        )
        .expect("trains");
        let probs = out.model.predict_sequence(&val_seqs[0]).expect("predicts");
        let bits = probs
            .iter()
            .fold(0u64, |h, p| h.rotate_left(5) ^ u64::from(p.to_bits()));
        let losses: Vec<f64> = out.log.epochs.iter().map(|e| e.train_loss).collect();
        println!("fingerprint {bits:016x} losses {losses:?}");
    }

    #[test]
    fn early_stopping_returns_the_best_epoch() {
        let (train_seqs, val_seqs) = toy_data();
        // No later epoch can beat the first by 1e9: stop after `patience` more epochs and hand
        // back the first epoch's weights.
        let cfg = quick()
            .with_min_delta(1e9)
            .with_patience(2)
            .with_max_epochs(10);
        let stopped = train(
            &small_tcn(),
            &features(),
            &refs(&train_seqs),
            &refs(&val_seqs),
            &cfg,
        )
        .expect("trains");
        assert!(stopped.log.stopped_early);
        assert_eq!(stopped.log.epochs.len(), 3);
        assert_eq!(stopped.log.best_epoch, Some(1));
        let one = train(
            &small_tcn(),
            &features(),
            &refs(&train_seqs),
            &refs(&val_seqs),
            &cfg.with_max_epochs(1),
        )
        .expect("trains");
        assert_eq!(
            stopped
                .model
                .predict_sequence(&val_seqs[0])
                .expect("predicts"),
            one.model.predict_sequence(&val_seqs[0]).expect("predicts")
        );
    }

    #[test]
    fn every_parameter_gets_a_gradient() {
        let device = Device::flex().autodiff();
        let mut rng = ModelRng::seed_from_u64(0);
        let tcn = TcnConfig::new(2)
            .with_target_half(2)
            .with_weight_norm(true)
            .init(&device, &mut rng)
            .expect("valid");
        let tf = TransformerConfig::new(2)
            .with_input_window(5)
            .with_d_model(8)
            .with_n_heads(2)
            .with_d_ff(8)
            .with_encoder_layers(1)
            .with_decoder_layers(1)
            .with_target_half(2)
            .init(&device, &mut rng)
            .expect("valid");
        let x = crate::init::uniform_tensor([2, 2, 12], 1.0, &mut rng, &device);
        let onehot = Tensor::<4>::ones([2, 12, 5, 3], &device);
        fn tensors<M: Module>(m: &M) -> usize {
            struct Count(usize);
            impl burn::module::ModuleVisitor for Count {
                fn visit_float<const D: usize>(&mut self, _: &burn::module::Param<Tensor<D>>) {
                    self.0 += 1;
                }
            }
            let mut c = Count(0);
            m.visit(&mut c);
            c.0
        }
        let loss = target_window_loss(
            tcn.forward_tail(x.clone(), 0, Some(&mut rng)),
            onehot.clone(),
            1,
        );
        assert_eq!(
            GradientsParams::from_grads(loss.backward(), &tcn).len(),
            tensors(&tcn)
        );
        let loss = target_window_loss(tf.forward_tail(x, 0, Some(&mut rng)), onehot, 1);
        assert_eq!(
            GradientsParams::from_grads(loss.backward(), &tf).len(),
            tensors(&tf)
        );
    }

    #[test]
    fn the_transformer_trains_through_the_same_loop() {
        let (train_seqs, val_seqs) = toy_data();
        let arch = Architecture::Transformer(
            TransformerConfig::new(2)
                .with_d_model(16)
                .with_n_heads(2)
                .with_d_ff(32)
                .with_encoder_layers(1)
                .with_decoder_layers(1)
                .with_target_half(5),
        );
        let cfg = TrainConfig::transformer()
            .with_batch_size(2)
            .with_lr(3e-3)
            .with_max_epochs(3)
            .with_max_steps_per_epoch(Some(8));
        let out = train(
            &arch,
            &features(),
            &refs(&train_seqs[..2]),
            &refs(&val_seqs),
            &cfg,
        )
        .expect("trains");
        let log = &out.log;
        assert_eq!(log.epochs.len(), 3);
        assert!(
            log.epochs
                .iter()
                .all(|e| (1..=8).contains(&e.steps) && e.train_loss.is_finite())
        );
        assert!(log.epochs[2].train_loss < log.epochs[0].train_loss);
        let probs = out.model.predict_sequence(&val_seqs[0]).expect("predicts");
        assert_eq!(probs.len(), 300 * 11 * 3);
    }

    #[test]
    fn bad_inputs_are_refused() {
        let (train_seqs, _) = toy_data();
        let t = refs(&train_seqs);
        let one = vec!["left_thigh_angle".to_string()];
        assert!(train(&small_tcn(), &one, &t, &[], &quick()).is_err());
        assert!(train(&small_tcn(), &features(), &[], &[], &quick()).is_err());
        assert!(train(&small_tcn(), &features(), &t, &[], &quick().with_lr(0.0)).is_err());
        let (fit_part, val_part) = split_validation("toy", &t, 1, 0).expect("two users");
        assert_eq!(fit_part.len() + val_part.len(), 4);
        assert!(val_part.iter().all(|s| s.user == val_part[0].user));
        assert!(fit_part.iter().all(|s| s.user != val_part[0].user));
        assert!(split_validation("toy", &t, 2, 0).is_err());
    }
}

#[cfg(test)]
mod profile {
    use super::*;
    use crate::batch::Crop;
    use crate::tcn::TcnConfig;
    use crate::testutil::{features, toy_sequence};

    /// Where a training step's time goes (batch 32 × 512, default TCN). Run with
    /// `cargo test -p gaitcast-models step_profile -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn step_profile() {
        let seqs: Vec<Sequence> = (0..8).map(|i| toy_sequence("s", "u1", 3000, i)).collect();
        let refs: Vec<&Sequence> = seqs.iter().collect();
        let window = TargetWindow::new(60);
        let prepared = prepare(&refs, &features(), window).expect("prepares");
        let norm = Normalization::fit(&refs, &features()).expect("fits");
        let shape = CropShape {
            history: 56,
            len: 512,
        };
        let crops: Vec<Crop> = (0..32)
            .map(|i| Crop {
                seq: i % 8,
                start: 100 + 10 * i,
                skip: 56,
            })
            .collect();
        let device = Device::flex().autodiff();
        let mut rng = ModelRng::seed_from_u64(0);
        let mut net = TcnConfig::new(2).init(&device, &mut rng).expect("valid");
        let mut optim = AdamWConfig::new().init();
        let time = |label: &str, t: Instant| {
            println!("{label:>12}: {:7.1} ms", t.elapsed().as_secs_f64() * 1e3)
        };
        for rep in 0..3 {
            println!("rep {rep}");
            let t = Instant::now();
            let batch = make_batch(&prepared, &crops, shape, window, 3, &norm, None);
            let x = input_tensor(&batch, &device);
            time("batch", t);
            let t = Instant::now();
            let logits = net.forward_tail(x.clone(), 56, Some(&mut rng));
            let z = read_f32(logits.clone()).expect("f32");
            time("forward", t);
            let t = Instant::now();
            let dims = logits.dims();
            let loss = window_cross_entropy(&z, &batch.targets, 3, true);
            let g =
                Tensor::<4>::from_data(TensorData::new(loss.grad.expect("grad"), dims), &device);
            let surrogate = (logits * g).sum();
            time("loss", t);
            let t = Instant::now();
            let grads = surrogate.backward();
            time("backward", t);
            let t = Instant::now();
            let grads = GradientsParams::from_grads(grads, &net);
            net = optim.step(1e-3, net, grads);
            let _ = net.head.weight.val().into_data();
            time("optim", t);
            let plain = net.valid();
            let xp = x.clone().inner();
            let t = Instant::now();
            let _ = plain.forward_tail(xp, 56, None).into_data();
            time("fwd no-grad", t);
        }
    }
}
