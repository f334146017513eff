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

//!
//! The module is cut by concern: [`config`](self::TrainConfig) (the settings and the compute
//! device), the log, summary and fit check, the validation splits, and the training loop
//! (`fit`, private) that [`train`] and [`fine_tune`] share.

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

mod checkpoint;
mod config;
mod fit;
mod split;
mod summary;

pub use checkpoint::Checkpoints;
use checkpoint::{BlobReader, Blobs, KeyInputs, State, f32_bytes, f32s};
pub use config::{ComputeDevice, TrainConfig, TrainKernel};
pub use split::{split_validation, split_validation_share};
pub use summary::{
    EpochLog, FineTuneStart, FitCheck, LEARNED_LOSS_RATIO, LEARNED_VAL_AUROC, StartEval, TrainLog,
    TrainingSummary,
};

use fit::run;
use summary::chance_loss;

/// A trained model and its log.
#[derive(Debug, Clone)]
pub struct TrainOutcome {
    pub model: TrainedModel,
    pub log: TrainLog,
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
    run(None, arch, features, train, val, cfg, None, progress)
}

/// [`train_with_progress`] with a checkpoint after every epoch in `checkpoints` (`None`: none),
/// continuing from the one there when this training was interrupted: the outcome is the
/// uninterrupted training's, bit for bit (the log's `seconds` aside). See [`Checkpoints`].
pub fn train_checkpointed(
    arch: &Architecture,
    features: &[String],
    train: &[&Sequence],
    val: &[&Sequence],
    cfg: &TrainConfig,
    checkpoints: Option<&mut Checkpoints<'_>>,
    progress: &mut dyn FnMut(&EpochLog),
) -> Result<TrainOutcome> {
    run(None, arch, features, train, val, cfg, checkpoints, progress)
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
    fine_tune_checkpointed(start, arch, features, train, val, cfg, None, progress)
}

/// [`fine_tune_with_progress`], with `checkpoints` as [`train_checkpointed`] has them (`None`:
/// none).
#[allow(clippy::too_many_arguments)]
pub fn fine_tune_checkpointed(
    start: &TrainedModel,
    arch: &Architecture,
    features: &[String],
    train: &[&Sequence],
    val: &[&Sequence],
    cfg: &TrainConfig,
    checkpoints: Option<&mut Checkpoints<'_>>,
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
    run(
        Some(start),
        arch,
        features,
        train,
        val,
        cfg,
        checkpoints,
        progress,
    )
}

#[cfg(test)]
mod checkpoint_tests;
#[cfg(test)]
mod fine_tune_tests;
#[cfg(test)]
mod tests;
