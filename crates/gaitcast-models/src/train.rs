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
//! - **Fine-tuning.** [`fine_tune`] continues from a [`TrainedModel`]'s weights instead of a
//!   fresh initialisation: same architecture and features (checked), and the *starting model's*
//!   normalisation, never refitted, so the fine-tuned model reads inputs exactly as the original
//!   did. The optimiser state (AdamW's moments and step count) starts fresh; only the weights
//!   carry over. With validation sequences the starting weights are the baseline to beat
//!   ("epoch 0"): when no epoch improves on them by `min_delta`, they are returned unchanged. A
//!   fine-tune may ask for 0 epochs or a learning rate of 0 (both hand back the starting
//!   weights), which plain training refuses.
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
    AugmentConfig, Batch, Crop, CropShape, Prepared, batches, make_batch, plan_crops, prepare,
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
    /// Epochs that always run: early stopping may not stop before this epoch, and only an
    /// epoch from this one on can be kept as the best (a fine-tune's starting weights stay a
    /// candidate). 1 keeps every epoch eligible.
    #[config(default = 1)]
    pub min_epochs: usize,
    /// Average the validation loss per validation user (each user weighs the same, whatever
    /// their amount of data) instead of over all validation targets pooled.
    #[config(default = false)]
    pub val_loss_per_user: bool,
    /// How the caller chose the validation sequences, in words, for the model card (e.g. "20 %
    /// of every training user's sequences"); empty when not said.
    #[config(default = "String::new()")]
    pub validation_rule: String,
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
        self.check_for(false)
    }

    /// [`check`](Self::check); a fine-tune (`fine_tune`) may also have 0 epochs and a
    /// learning rate of 0.
    fn check_for(&self, fine_tune: bool) -> Result<()> {
        let bad = |m: &str| Err(ModelError::Config(format!("training: {m}")));
        if (self.max_epochs == 0 && !fine_tune) || self.batch_size == 0 || self.crop_len == 0 {
            return bad("max_epochs, batch_size and crop_len must be positive");
        }
        if !(self.lr.is_finite() && (self.lr > 0.0 || (fine_tune && self.lr == 0.0))) {
            return bad(if fine_tune {
                "the learning rate must be >= 0"
            } else {
                "the learning rate must be positive"
            });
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
        if self.min_epochs == 0 || (self.min_epochs > self.max_epochs && self.max_epochs > 0) {
            return bad(&format!(
                "min_epochs must be in 1..=max_epochs ({}), got {}",
                self.max_epochs, self.min_epochs
            ));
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
    /// The epoch whose weights were returned; `Some(0)` for a fine-tune that kept its starting
    /// weights.
    pub best_epoch: Option<usize>,
    pub stopped_early: bool,
    /// A fine-tune's starting weights on the validation sequences, before the first step (the
    /// baseline its epochs must beat); `None` for training from scratch or without validation.
    #[serde(default)]
    pub start: Option<StartEval>,
}

/// Validation loss and AUROC at offset 0 of the weights a fine-tune starts from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StartEval {
    pub val_loss: Option<f64>,
    pub val_auroc0: Option<f64>,
}

/// What a fine-tuned model started from, stored in its [`TrainingSummary`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FineTuneStart {
    /// The starting model's own summary (itself fine-tuned, for a chain of fine-tunes), when it
    /// has one.
    pub training: Option<Box<TrainingSummary>>,
    /// The starting weights on this fine-tune's validation sequences.
    pub val_loss: Option<f64>,
    pub val_auroc0: Option<f64>,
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
    /// Set when the model was fine-tuned from another one (`config` is then the fine-tune's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fine_tuned_from: Option<FineTuneStart>,
    /// Whether the kept weights learned anything (absent in models trained before the check).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fit_check: Option<FitCheck>,
}

/// A kept model's training loss below this fraction of the constant predictor's loss counts as
/// learning. A sanity floor, not a tuned threshold: a model that learned the walking modes sits
/// far below it (HuGaDB TCNs end near 0.3–0.5 of it).
pub const LEARNED_LOSS_RATIO: f64 = 0.9;
/// A kept model's validation AUROC at offset 0 below this counts as not learned (chance is 0.5).
pub const LEARNED_VAL_AUROC: f64 = 0.7;

/// Whether a trained model learned: its kept epoch's training loss against the loss of the best
/// constant predictor (the entropy of the training targets' class frequencies), and its
/// validation AUROC at offset 0. A model that fails either is flagged, never silently reported.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitCheck {
    /// Cross-entropy (nats) of predicting the training class frequencies everywhere.
    pub chance_loss: f64,
    /// The kept epoch's training loss; `None` when a fine-tune kept its starting weights.
    pub train_loss: Option<f64>,
    pub val_auroc0: Option<f64>,
    pub learned: bool,
    /// Why it is flagged (empty when learned).
    pub reasons: Vec<String>,
}

impl FitCheck {
    /// Judges a kept epoch: `train_loss` against `chance_loss`, and `val_auroc0`.
    pub fn judge(chance_loss: f64, train_loss: Option<f64>, val_auroc0: Option<f64>) -> Self {
        let mut reasons = Vec::new();
        if let Some(l) = train_loss
            && l >= LEARNED_LOSS_RATIO * chance_loss
        {
            reasons.push(format!(
                "training loss {l:.3} is not below {LEARNED_LOSS_RATIO} × the constant \
                 predictor's {chance_loss:.3}"
            ));
        }
        if let Some(a) = val_auroc0
            && a < LEARNED_VAL_AUROC
        {
            reasons.push(format!(
                "validation AUROC at offset 0 is {a:.3} (< {LEARNED_VAL_AUROC})"
            ));
        }
        Self {
            chance_loss,
            train_loss,
            val_auroc0,
            learned: reasons.is_empty(),
            reasons,
        }
    }
}

/// The entropy (nats) of the class frequencies of every target: the loss of the best constant
/// predictor. 0 when there is no target.
fn chance_loss(prepared: &[Prepared], classes: usize) -> f64 {
    let mut counts = vec![0usize; classes];
    for p in prepared {
        for &c in &p.targets {
            if c >= 0 && (c as usize) < classes {
                counts[c as usize] += 1;
            }
        }
    }
    let total: usize = counts.iter().sum();
    if total == 0 {
        return 0.0;
    }
    counts
        .iter()
        .filter(|&&n| n > 0)
        .map(|&n| {
            let f = n as f64 / total as f64;
            -f * f.ln()
        })
        .sum()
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

/// Holds out a share of every user's sequences for validation, so that validation represents
/// the whole training population instead of one drawn user: of a user's `n` sequences,
/// `⌈share · n⌉` (at least 1, at most `n − 1`; none of a user with a single sequence) are drawn
/// by `seed` and the user's own name, so one user's draw does not depend on which other users
/// are present. Returns (fit, validation), each in the input order.
pub fn split_validation_share<'a>(
    seqs: &[&'a Sequence],
    share: f64,
    seed: u64,
) -> Result<(Vec<&'a Sequence>, Vec<&'a Sequence>)> {
    use rand::seq::SliceRandom;
    if !(share.is_finite() && share > 0.0 && share < 1.0) {
        return Err(ModelError::Config(format!(
            "the validation share must be in (0, 1), got {share}"
        )));
    }
    let mut by_user: std::collections::BTreeMap<&str, Vec<&str>> = Default::default();
    for s in seqs {
        by_user
            .entry(s.user.as_str())
            .or_default()
            .push(s.id.as_str());
    }
    let mut held: std::collections::BTreeSet<(&str, &str)> = Default::default();
    for (user, mut ids) in by_user {
        let n = ids.len();
        if n < 2 {
            continue;
        }
        ids.sort_unstable();
        let take = ((share * n as f64).ceil() as usize).clamp(1, n - 1);
        // FNV-1a of the user's name, mixed with the seed: a stable per-user stream.
        let h = user.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
        });
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ h);
        ids.shuffle(&mut rng);
        held.extend(ids[..take].iter().map(|id| (user, *id)));
    }
    let (val, fit): (Vec<&Sequence>, Vec<&Sequence>) = seqs
        .iter()
        .copied()
        .partition(|s| held.contains(&(s.user.as_str(), s.id.as_str())));
    if fit.is_empty() {
        return Err(ModelError::Training(
            "the validation share leaves no sequence to train on".into(),
        ));
    }
    Ok((fit, val))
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
    run(None, arch, features, train, val, cfg, progress)
}

/// Fine-tunes `start` on `train` (early stopping on `val`, which may be empty): training as
/// [`train`], but from `start`'s weights and with `start`'s input normalisation, which is kept,
/// not refitted. `arch` and `features` must be `start`'s (an error otherwise), so a caller
/// states what it expects to continue. AdamW's state starts fresh. With validation sequences,
/// `start`'s weights count as epoch 0: they are returned when no epoch beats them. `cfg` may
/// have 0 epochs or a learning rate of 0, which return `start`'s weights. Deterministic for
/// `cfg.seed`, as training is.
pub fn fine_tune(
    start: &TrainedModel,
    arch: &Architecture,
    features: &[String],
    train: &[&Sequence],
    val: &[&Sequence],
    cfg: &TrainConfig,
) -> Result<TrainOutcome> {
    fine_tune_with_progress(start, arch, features, train, val, cfg, &mut |_| {})
}

/// [`fine_tune`], calling `progress` after every epoch.
pub fn fine_tune_with_progress(
    start: &TrainedModel,
    arch: &Architecture,
    features: &[String],
    train: &[&Sequence],
    val: &[&Sequence],
    cfg: &TrainConfig,
    progress: &mut dyn FnMut(&EpochLog),
) -> Result<TrainOutcome> {
    let meta = &start.meta;
    if *arch != meta.architecture {
        return Err(ModelError::Config(format!(
            "cannot fine-tune: the starting model is a {} {:?}, the fine-tune asks for a {} {:?}",
            meta.architecture.name(),
            meta.architecture,
            arch.name(),
            arch
        )));
    }
    if features != meta.features.as_slice() {
        return Err(ModelError::Input(format!(
            "cannot fine-tune: the starting model reads [{}], the fine-tune names [{}]",
            meta.features.join(", "),
            features.join(", ")
        )));
    }
    if meta.classes != Class::ALL {
        return Err(ModelError::Config(format!(
            "cannot fine-tune: the starting model's classes {:?} are not the data's {:?}",
            meta.classes,
            Class::ALL
        )));
    }
    if let Some(s) = train.iter().chain(val).find(|s| s.rate_hz != meta.rate_hz) {
        return Err(ModelError::Input(format!(
            "cannot fine-tune: sequence {} is sampled at {} Hz, the starting model at {} Hz",
            s.id, s.rate_hz, meta.rate_hz
        )));
    }
    run(Some(start), arch, features, train, val, cfg, progress)
}

/// Training from scratch (`start` = `None`) or from `start`'s weights.
fn run(
    start: Option<&TrainedModel>,
    arch: &Architecture,
    features: &[String],
    train: &[&Sequence],
    val: &[&Sequence],
    cfg: &TrainConfig,
    progress: &mut dyn FnMut(&EpochLog),
) -> Result<TrainOutcome> {
    cfg.check_for(start.is_some())?;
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
    // A fine-tune reads inputs the way its starting model does.
    let normalization = match start {
        Some(m) => m.meta.normalization.clone(),
        None => Normalization::fit(train, features)?,
    };
    // Each validation sequence's user, as an index, for the per-user validation loss.
    let mut val_user_names: Vec<&str> = val.iter().map(|s| s.user.as_str()).collect();
    val_user_names.sort_unstable();
    val_user_names.dedup();
    let val_user = val
        .iter()
        .map(|s| val_user_names.binary_search(&s.user.as_str()).unwrap_or(0))
        .collect();
    let ctx = Context {
        cfg,
        window,
        norm: &normalization,
        train: prepare(train, features, window)?,
        val: prepare(val, features, window)?,
        val_user,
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
    let network = match start {
        // The starting weights, trainable again, on the autodiff device (fork gives them their
        // own graph; the start model is untouched).
        Some(m) => match &m.network {
            Network::Tcn(n) => Network::Tcn(n.clone().train().fork(&train_device)),
            Network::Transformer(n) => Network::Transformer(n.clone().train().fork(&train_device)),
        },
        None => arch.init(&train_device, &mut rng)?,
    };
    let baseline = start.is_some();
    let (network, log) = match network {
        Network::Tcn(net) => {
            let (net, log) = fit(net, &ctx, baseline, &mut rng, progress)?;
            (Network::Tcn(net), log)
        }
        Network::Transformer(net) => {
            let (net, log) = fit(net, &ctx, baseline, &mut rng, progress)?;
            (Network::Transformer(net), log)
        }
    };
    let best = log
        .best_epoch
        .and_then(|e| log.epochs.iter().find(|l| l.epoch == e));
    let fit_check = FitCheck::judge(
        chance_loss(&ctx.train, arch.n_classes()),
        best.map(|l| l.train_loss),
        match (log.best_epoch, log.start) {
            (Some(0), Some(s)) => s.val_auroc0,
            _ => best.and_then(|l| l.val_auroc0),
        },
    );
    let (best_val_loss, best_val_auroc0) = match (log.best_epoch, log.start) {
        (Some(0), Some(s)) => (s.val_loss, s.val_auroc0),
        _ => (
            best.and_then(|l| l.val_loss),
            best.and_then(|l| l.val_auroc0),
        ),
    };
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
        best_val_loss,
        best_val_auroc0,
        fine_tuned_from: start.map(|m| FineTuneStart {
            training: m.meta.training.clone().map(Box::new),
            val_loss: log.start.and_then(|s| s.val_loss),
            val_auroc0: log.start.and_then(|s| s.val_auroc0),
        }),
        fit_check: Some(fit_check),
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
    /// The user (an index) of each validation sequence.
    val_user: Vec<usize>,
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
/// on the plain device. With `baseline` (fine-tuning) the network's starting weights are
/// evaluated first and count as epoch 0 (returned when no epoch beats them, or when there are
/// no epochs).
fn fit<N>(
    mut net: N,
    ctx: &Context<'_>,
    baseline: bool,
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
    // Validation batches, one group per user when the loss is averaged per user (a batch never
    // mixes users then), else one group for all.
    let val_crops = plan_crops(&ctx.val, shape, None);
    let val_batches: Vec<Vec<Vec<Crop>>> = if cfg.val_loss_per_user {
        let mut by_user: std::collections::BTreeMap<usize, Vec<Crop>> = Default::default();
        for c in val_crops {
            by_user.entry(ctx.val_user[c.seq]).or_default().push(c);
        }
        by_user
            .into_values()
            .map(|crops| batches(crops, cfg.batch_size, None))
            .collect()
    } else {
        vec![batches(val_crops, cfg.batch_size, None)]
    };
    let no_validation = val_batches.iter().all(Vec::is_empty);
    let mut log = TrainLog {
        epochs: Vec::new(),
        best_epoch: None,
        stopped_early: false,
        start: None,
    };
    let mut best: Option<(f64, N)> = None;
    let mut since_best = 0usize;
    if baseline {
        let start_net = net.valid();
        let (val_loss, val_auroc0) = if no_validation {
            (None, None)
        } else {
            evaluate(&start_net, ctx, shape, &val_batches, classes)?
        };
        if val_loss.is_some() {
            log.start = Some(StartEval {
                val_loss,
                val_auroc0,
            });
        }
        best = Some((val_loss.unwrap_or(f64::INFINITY), start_net));
        log.best_epoch = Some(0);
    }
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
        let (val_loss, val_auroc0) = if no_validation {
            (None, None)
        } else {
            evaluate(&eval_net, ctx, shape, &val_batches, classes)?
        };
        // Lower validation loss is better; without validation the last epoch is the best.
        // Epochs before `min_epochs` are never kept.
        let eligible = epoch >= cfg.min_epochs;
        let improved = eligible
            && match (val_loss, &best) {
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
        if eligible && val_loss.is_some() && since_best >= cfg.patience && epoch < cfg.max_epochs {
            log.stopped_early = true;
            break;
        }
    }
    let (_, net) = best.ok_or_else(|| ModelError::Training("no epoch finished".into()))?;
    Ok((net, log))
}

/// Validation loss and AUROC at offset 0 of `net` (plain device) over `groups`.
/// `users` holds one group of batches per user when the loss is averaged per user (the mean of
/// the users' mean losses), else a single group (the mean over all targets).
fn evaluate<N: SequenceNet>(
    net: &N,
    ctx: &Context<'_>,
    shape: CropShape,
    users: &[Vec<Vec<Crop>>],
    classes: usize,
) -> Result<(Option<f64>, Option<f64>)> {
    let device = net
        .devices()
        .first()
        .cloned()
        .ok_or_else(|| ModelError::Training("the network has no device".into()))?;
    let mut probs0: Vec<f32> = Vec::new();
    let mut labels0: Vec<usize> = Vec::new();
    let half = ctx.window.half;
    let mut means: Vec<f64> = Vec::new();
    for groups in users {
        let (mut loss_sum, mut count) = (0f64, 0usize);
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
        if count > 0 {
            means.push(loss_sum / count as f64);
        }
    }
    if means.is_empty() {
        return Ok((None, None));
    }
    let auroc = if labels0.is_empty() {
        None
    } else {
        gaitcast_eval::ovr_macro_auroc(&probs0, classes, &labels0)
            .ok()
            .map(|a| a.macro_auroc)
    };
    Ok((Some(means.iter().sum::<f64>() / means.len() as f64), auroc))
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

    pub(super) fn small_tcn() -> Architecture {
        Architecture::Tcn(
            TcnConfig::new(2)
                .with_channels(vec![8, 8, 8])
                .with_target_half(5),
        )
    }

    pub(super) fn quick() -> TrainConfig {
        TrainConfig::new()
            .with_crop_len(64)
            .with_batch_size(4)
            .with_lr(1e-2)
            .with_max_epochs(6)
            .with_patience(100)
    }

    pub(super) fn refs(s: &[Sequence]) -> Vec<&Sequence> {
        s.iter().collect()
    }

    /// The small TCN trained on the toy data with `cfg`, validated on the toy validation user.
    fn train_toy(cfg: &TrainConfig) -> TrainOutcome {
        let (train_seqs, val_seqs) = toy_data();
        train(
            &small_tcn(),
            &features(),
            &refs(&train_seqs),
            &refs(&val_seqs),
            cfg,
        )
        .expect("trains")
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
    fn min_epochs_keeps_no_earlier_epoch_and_does_not_stop_before() {
        let (train_seqs, _) = toy_data();
        // No epoch beats the first eligible one by 1e9; with min_epochs 4 the first eligible
        // epoch is 4, so epochs 1..=3 always run and are never kept.
        let cfg = quick()
            .with_min_delta(1e9)
            .with_patience(2)
            .with_max_epochs(10)
            .with_min_epochs(4);
        let out = train_toy(&cfg);
        assert_eq!(out.log.best_epoch, Some(4));
        assert!(out.log.stopped_early);
        assert_eq!(out.log.epochs.len(), 6, "4, then patience 2");
        assert!(out.log.epochs.iter().take(3).all(|e| !e.best));
        let summary = out.model.meta.training.as_ref().expect("summary");
        assert_eq!(summary.best_epoch, Some(4));
        // min_epochs beyond max_epochs, or 0, is refused.
        for bad in [
            cfg.clone().with_min_epochs(11),
            cfg.clone().with_min_epochs(0),
        ] {
            let e = train(&small_tcn(), &features(), &refs(&train_seqs), &[], &bad)
                .expect_err("refused");
            assert!(e.to_string().contains("min_epochs"), "{e}");
        }
    }

    #[test]
    fn a_share_of_every_users_sequences_is_held_out() {
        let seqs: Vec<Sequence> = (0..10)
            .map(|i| {
                let user = match i {
                    0..=4 => "a",
                    5..=8 => "b",
                    _ => "c",
                };
                toy_sequence(&format!("s{i}"), user, 100, i)
            })
            .collect();
        let all = refs(&seqs);
        let (fit, val) = split_validation_share(&all, 0.2, 7).expect("splits");
        let count = |v: &[&Sequence], u: &str| v.iter().filter(|s| s.user.as_str() == u).count();
        // ⌈0.2 · 5⌉ = 1 of a's five, ⌈0.2 · 4⌉ = 1 of b's four, none of c's only one.
        assert_eq!(
            (count(&val, "a"), count(&val, "b"), count(&val, "c")),
            (1, 1, 0)
        );
        assert_eq!(fit.len() + val.len(), seqs.len());
        assert!(fit.iter().all(|f| !val.iter().any(|v| v.id == f.id)));
        // A large share still leaves every user one sequence to train on.
        let (fit9, val9) = split_validation_share(&all, 0.9, 7).expect("splits");
        assert_eq!((count(&val9, "a"), count(&fit9, "a")), (4, 1));
        assert_eq!(count(&fit9, "c"), 1);
        // Deterministic for a seed, and one user's draw ignores which other users are there.
        let (_, again) = split_validation_share(&all, 0.2, 7).expect("splits");
        assert_eq!(
            val.iter().map(|s| &s.id).collect::<Vec<_>>(),
            again.iter().map(|s| &s.id).collect::<Vec<_>>()
        );
        let only_a: Vec<&Sequence> = all
            .iter()
            .copied()
            .filter(|s| s.user.as_str() == "a")
            .collect();
        let (_, val_a) = split_validation_share(&only_a, 0.2, 7).expect("splits");
        let held_a: Vec<&String> = val
            .iter()
            .filter(|s| s.user.as_str() == "a")
            .map(|s| &s.id)
            .collect();
        assert_eq!(val_a.iter().map(|s| &s.id).collect::<Vec<_>>(), held_a);
        // Other seeds draw other sequences (some seed among a few must differ).
        assert!((0..8).any(|seed| {
            let (_, v) = split_validation_share(&all, 0.2, seed).expect("splits");
            v.iter().map(|s| &s.id).collect::<Vec<_>>()
                != val.iter().map(|s| &s.id).collect::<Vec<_>>()
        }));
        for bad in [0.0, 1.0, f64::NAN] {
            assert!(split_validation_share(&all, bad, 0).is_err());
        }
    }

    #[test]
    fn the_per_user_validation_loss_is_the_mean_of_the_users_losses() {
        let (train_seqs, _) = toy_data();
        let model = train(&small_tcn(), &features(), &refs(&train_seqs), &[], &quick())
            .expect("trains")
            .model;
        // Two validation users of very different lengths: pooled, the long one dominates.
        let long = toy_sequence("long", "v1", 900, 41);
        let short = toy_sequence("short", "v2", 120, 42);
        // A fine-tune of 0 epochs only evaluates its starting weights on the validation set.
        let loss = |val: &[&Sequence], per_user: bool| {
            let cfg = quick().with_max_epochs(0).with_val_loss_per_user(per_user);
            fine_tune(
                &model,
                &small_tcn(),
                &features(),
                &refs(&train_seqs),
                val,
                &cfg,
            )
            .expect("evaluates")
            .log
            .start
            .and_then(|s| s.val_loss)
            .expect("a validation loss")
        };
        let (l_long, l_short) = (loss(&[&long], true), loss(&[&short], true));
        let per_user = loss(&[&long, &short], true);
        let pooled = loss(&[&long, &short], false);
        assert!(
            (per_user - (l_long + l_short) / 2.0).abs() < 1e-9,
            "{per_user} vs {l_long} {l_short}"
        );
        assert!((l_long - l_short).abs() > 1e-6, "the users differ");
        assert!(
            (pooled - per_user).abs() > 1e-9,
            "pooling weighs by targets"
        );
        let (lo, hi) = if l_long < l_short {
            (l_long, l_short)
        } else {
            (l_short, l_long)
        };
        assert!(lo <= pooled && pooled <= hi);
    }

    #[test]
    fn a_model_that_did_not_learn_is_flagged() {
        // A learning rate far too small to move the weights: the loss stays at initialisation.
        let stuck = train_toy(&quick().with_lr(1e-12).with_max_epochs(1));
        let check = stuck
            .model
            .meta
            .training
            .as_ref()
            .and_then(|t| t.fit_check.clone())
            .expect("a fit check");
        assert!(!check.learned, "{check:?}");
        assert!(!check.reasons.is_empty());
        let learned = train_toy(&quick());
        let check = learned
            .model
            .meta
            .training
            .as_ref()
            .and_then(|t| t.fit_check.clone())
            .expect("check");
        assert!(check.learned, "{check:?}");
        assert!(learned.model.model_card().contains("fit check: learned"));
        assert!(stuck.model.model_card().contains("NOT LEARNED"));
    }

    #[test]
    fn the_fit_check_judges_loss_against_the_constant_predictor_and_auroc() {
        // Class frequencies 1/2, 1/4, 1/4: entropy 1.5 ln 2.
        let p = Prepared {
            raw: vec![vec![0.0; 4]],
            targets: vec![1, 1, 0, 2, -1],
            len: 4,
        };
        let h = chance_loss(std::slice::from_ref(&p), 3);
        assert!((h - 1.5 * std::f64::consts::LN_2).abs() < 1e-12, "{h}");
        assert_eq!(chance_loss(&[], 3), 0.0);
        assert!(FitCheck::judge(h, Some(0.5 * h), Some(0.9)).learned);
        let by_loss = FitCheck::judge(h, Some(0.95 * h), Some(0.9));
        assert!(
            !by_loss.learned && by_loss.reasons.len() == 1,
            "{by_loss:?}"
        );
        let by_auroc = FitCheck::judge(h, Some(0.5 * h), Some(0.6));
        assert!(!by_auroc.learned && by_auroc.reasons[0].contains("AUROC"));
        // Nothing to judge: not flagged.
        assert!(FitCheck::judge(h, None, None).learned);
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
mod fine_tune_tests {
    use super::*;
    use crate::tcn::TcnConfig;
    use crate::testutil::{features, toy_sequence};
    use crate::transformer::TransformerConfig;

    use super::tests::{refs, small_tcn};

    /// The unit tests' quick training settings, at 3 epochs.
    fn quick() -> TrainConfig {
        super::tests::quick().with_max_epochs(3)
    }

    /// The toy data of four users, and a start model trained on it.
    fn start() -> (Vec<Sequence>, TrainedModel) {
        let seqs: Vec<Sequence> = (0..4)
            .map(|i| toy_sequence(&format!("t{i}"), &format!("u{}", i % 2), 400, i))
            .collect();
        let model = train(&small_tcn(), &features(), &refs(&seqs), &[], &quick())
            .expect("trains")
            .model;
        (seqs, model)
    }

    /// A new user whose signals read differently: larger swings, shifted by `offset` degrees.
    fn new_user(user: &str, count: u64, offset: f32) -> Vec<Sequence> {
        (0..count)
            .map(|i| {
                let mut s = toy_sequence(&format!("{user}-{i}"), user, 400, 100 + i);
                for col in &mut s.columns {
                    for v in col.iter_mut() {
                        *v = 1.4 * *v + offset;
                    }
                }
                s
            })
            .collect()
    }

    /// Mean cross-entropy of `model` over every (step, offset) target of `seqs`, evaluated
    /// without dropout or augmentation.
    fn loss_on(model: &TrainedModel, seqs: &[Sequence]) -> f64 {
        let half = model.meta.architecture.target_half() as isize;
        let (mut sum, mut count) = (0f64, 0usize);
        for s in seqs {
            let p = model.predict_sequence(s).expect("predicts");
            let w = (2 * half + 1) as usize;
            for t in 0..s.len() {
                for o in -half..=half {
                    if let Some(c) = gaitcast_data::window::label_at(&s.labels, t, o) {
                        let i = (t * w + (o + half) as usize) * 3 + c.index();
                        sum -= f64::from(p[i].max(1e-12)).ln();
                        count += 1;
                    }
                }
            }
        }
        sum / count as f64
    }

    /// Every parameter value of a model's network, in visiting order.
    fn weights(model: &TrainedModel) -> Vec<f32> {
        struct Collect(Vec<f32>);
        impl burn::module::ModuleVisitor for Collect {
            fn visit_float<const D: usize>(&mut self, p: &burn::module::Param<Tensor<D>>) {
                self.0.extend(
                    p.val()
                        .into_data()
                        .try_to_vec::<f32>()
                        .expect("f32 parameters"),
                );
            }
        }
        let mut c = Collect(Vec::new());
        match &model.network {
            Network::Tcn(n) => n.visit(&mut c),
            Network::Transformer(n) => n.visit(&mut c),
        }
        c.0
    }

    #[test]
    fn fine_tuning_with_no_step_or_no_learning_rate_keeps_the_weights() {
        let (_, model) = start();
        let data = new_user("n", 2, 5.0);
        let d = refs(&data);
        let before = weights(&model);
        // A learning rate of 0 (weight decay included: AdamW scales it by the rate) and no
        // validation: the last epoch's weights, which are the start's.
        let zero_lr = fine_tune(
            &model,
            &small_tcn(),
            &features(),
            &d,
            &[],
            &quick().with_lr(0.0),
        )
        .expect("fine-tunes");
        assert_eq!(zero_lr.log.epochs.len(), 3);
        assert!(zero_lr.log.epochs.iter().all(|e| e.steps > 0));
        assert_eq!(weights(&zero_lr.model), before);
        assert_eq!(
            zero_lr.model.predict_sequence(&data[0]).expect("predicts"),
            model.predict_sequence(&data[0]).expect("predicts")
        );
        // No epoch at all: the start, with or without validation.
        for val in [vec![], vec![&data[1]]] {
            let none = fine_tune(
                &model,
                &small_tcn(),
                &features(),
                &d[..1],
                &val,
                &quick().with_max_epochs(0),
            )
            .expect("fine-tunes");
            assert!(none.log.epochs.is_empty());
            assert_eq!(none.log.best_epoch, Some(0));
            assert_eq!(none.log.start.is_some(), !val.is_empty());
            assert_eq!(weights(&none.model), before);
        }
        // Plain training still refuses both.
        assert!(train(&small_tcn(), &features(), &d, &[], &quick().with_lr(0.0)).is_err());
        assert!(
            train(
                &small_tcn(),
                &features(),
                &d,
                &[],
                &quick().with_max_epochs(0)
            )
            .is_err()
        );
        assert!(
            fine_tune(
                &model,
                &small_tcn(),
                &features(),
                &d,
                &[],
                &quick().with_lr(-1e-3)
            )
            .is_err()
        );
    }

    #[test]
    fn fine_tuning_lowers_the_loss_on_new_data_and_keeps_the_normalisation() {
        let (old, model) = start();
        let data = new_user("n", 3, 12.0);
        let cfg = quick().with_max_epochs(4).with_lr(3e-3);
        let tuned = fine_tune(&model, &small_tcn(), &features(), &refs(&data), &[], &cfg)
            .expect("fine-tunes");
        let (before, after) = (loss_on(&model, &data), loss_on(&tuned.model, &data));
        assert!(
            after < 0.9 * before,
            "loss on the new user {before} → {after}"
        );
        // The inputs are read as the start read them, not refitted on the new user.
        assert_eq!(tuned.model.meta.normalization, model.meta.normalization);
        assert_ne!(
            tuned.model.meta.normalization,
            Normalization::fit(&refs(&data), &features()).expect("fits")
        );
        assert_eq!(
            model.meta.normalization,
            Normalization::fit(&refs(&old), &features()).expect("fits")
        );
        // The summary says where it came from, and survives the artifact round trip.
        let summary = tuned.model.meta.training.as_ref().expect("summary");
        assert_eq!(summary.train_users, vec!["n"]);
        assert_eq!(summary.config, cfg);
        let from = summary.fine_tuned_from.as_ref().expect("fine-tuned");
        assert_eq!(from.training.as_deref(), model.meta.training.as_ref());
        assert!(
            model
                .meta
                .training
                .as_ref()
                .expect("start summary")
                .fine_tuned_from
                .is_none()
        );
        let dir = tempfile::tempdir().expect("temp dir");
        tuned.model.save(dir.path()).expect("saves");
        let loaded = TrainedModel::load(dir.path()).expect("loads");
        assert_eq!(loaded.meta, tuned.model.meta);
        // A loaded model fine-tunes like the one in memory (same weights, same seed).
        let again = fine_tune(&loaded, &small_tcn(), &features(), &refs(&data), &[], &cfg)
            .expect("fine-tunes a loaded model");
        let twice = fine_tune(
            &tuned.model,
            &small_tcn(),
            &features(),
            &refs(&data),
            &[],
            &cfg,
        )
        .expect("fine-tunes again");
        assert_eq!(weights(&again.model), weights(&twice.model));
        assert_eq!(
            again
                .model
                .meta
                .training
                .as_ref()
                .expect("summary")
                .fine_tuned_from
                .as_ref()
                .and_then(|f| f.training.as_ref())
                .and_then(|t| t.fine_tuned_from.as_ref())
                .map(|f| f.training.is_some()),
            Some(true),
            "a chain of fine-tunes keeps its history"
        );
    }

    #[test]
    fn fine_tuning_is_deterministic_and_stops_early_on_the_start() {
        let (_, model) = start();
        let data = new_user("n", 2, 5.0);
        let val = new_user("v", 1, 5.0);
        let cfg = quick().with_max_epochs(2).with_augment(
            AugmentConfig::new()
                .with_angle_offset_deg(5.0)
                .with_gain(0.1),
        );
        let run = |seed: u64| {
            let out = fine_tune(
                &model,
                &small_tcn(),
                &features(),
                &refs(&data),
                &refs(&val),
                &cfg.clone().with_seed(seed),
            )
            .expect("fine-tunes");
            let losses: Vec<f64> = out.log.epochs.iter().map(|e| e.train_loss).collect();
            (losses, out.log.start, weights(&out.model))
        };
        let a = run(3);
        assert_eq!(a, run(3));
        assert_ne!(a.0, run(4).0);
        assert!(a.1.and_then(|s| s.val_loss).is_some(), "start evaluated");
        // No epoch can beat the start by 1e9: stop after `patience` epochs, keep the start.
        let stopped = fine_tune(
            &model,
            &small_tcn(),
            &features(),
            &refs(&data),
            &refs(&val),
            &quick()
                .with_min_delta(1e9)
                .with_patience(2)
                .with_max_epochs(10),
        )
        .expect("fine-tunes");
        assert!(stopped.log.stopped_early);
        assert_eq!(stopped.log.epochs.len(), 2);
        assert_eq!(stopped.log.best_epoch, Some(0));
        assert!(stopped.log.epochs.iter().all(|e| !e.best));
        assert_eq!(weights(&stopped.model), weights(&model));
        let summary = stopped.model.meta.training.as_ref().expect("summary");
        assert_eq!(summary.best_epoch, Some(0));
        assert_eq!(
            summary.best_val_loss,
            stopped.log.start.and_then(|s| s.val_loss)
        );
        // An improving fine-tune keeps a later epoch.
        let improving = fine_tune(
            &model,
            &small_tcn(),
            &features(),
            &refs(&data),
            &refs(&val),
            &quick().with_max_epochs(3),
        )
        .expect("fine-tunes");
        assert_ne!(improving.log.best_epoch, Some(0));
    }

    #[test]
    fn fine_tuning_refuses_another_architecture_or_other_features() {
        let (_, model) = start();
        let data = new_user("n", 1, 0.0);
        let d = refs(&data);
        let other = Architecture::Tcn(
            TcnConfig::new(2)
                .with_channels(vec![8, 8, 16])
                .with_target_half(5),
        );
        let err = fine_tune(&model, &other, &features(), &d, &[], &quick()).expect_err("arch");
        assert!(matches!(err, ModelError::Config(_)), "{err}");
        assert!(err.to_string().contains("cannot fine-tune"), "{err}");
        let tf = Architecture::Transformer(TransformerConfig::new(2).with_target_half(5));
        assert!(fine_tune(&model, &tf, &features(), &d, &[], &quick()).is_err());
        let half = Architecture::Tcn(
            TcnConfig::new(2)
                .with_channels(vec![8, 8, 8])
                .with_target_half(7),
        );
        assert!(fine_tune(&model, &half, &features(), &d, &[], &quick()).is_err());
        // Same count, other order: the start would read the columns swapped.
        let swapped: Vec<String> = features().into_iter().rev().collect();
        let err = fine_tune(&model, &small_tcn(), &swapped, &d, &[], &quick()).expect_err("order");
        assert!(matches!(err, ModelError::Input(_)), "{err}");
        let one = vec!["left_thigh_angle".to_string()];
        assert!(fine_tune(&model, &small_tcn(), &one, &d, &[], &quick()).is_err());
        // The data lacks a feature, or runs at another rate.
        let mut renamed = data[0].clone();
        renamed.feature_names[1] = "right_shank_angle".into();
        assert!(
            fine_tune(
                &model,
                &small_tcn(),
                &features(),
                &[&renamed],
                &[],
                &quick()
            )
            .is_err()
        );
        let mut fast = data[0].clone();
        fast.rate_hz = 60.0;
        let err = fine_tune(&model, &small_tcn(), &features(), &[&fast], &[], &quick())
            .expect_err("rate");
        assert!(err.to_string().contains("Hz"), "{err}");
    }

    #[test]
    fn a_transformer_fine_tunes_too() {
        let seqs: Vec<Sequence> = (0..2)
            .map(|i| toy_sequence(&format!("t{i}"), "u0", 300, i))
            .collect();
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
            .with_max_epochs(1)
            .with_max_steps_per_epoch(Some(3));
        let model = train(&arch, &features(), &refs(&seqs), &[], &cfg)
            .expect("trains")
            .model;
        let data = new_user("n", 1, 5.0);
        let kept = fine_tune(
            &model,
            &arch,
            &features(),
            &refs(&data),
            &[],
            &cfg.clone().with_lr(0.0),
        )
        .expect("fine-tunes");
        assert_eq!(weights(&kept.model), weights(&model));
        let moved =
            fine_tune(&model, &arch, &features(), &refs(&data), &[], &cfg).expect("fine-tunes");
        assert_ne!(weights(&moved.model), weights(&model));
        assert_eq!(moved.model.meta.normalization, model.meta.normalization);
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
