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
//! - **Fine-tuning.** [`Training::from`] continues from a [`TrainedModel`]'s weights instead of
//!   a fresh initialisation: same architecture and features (checked), and the *starting model's*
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
//! - **Checkpoints.** With [`Training::checkpoints`] the state after every epoch is written
//!   down, and a training that was interrupted continues from it bit for bit ([`Checkpoints`]).
//!
//! One entry point, [`Training`]: a request (architecture, features, training and validation
//! sequences, configuration), optionally a model to fine-tune, checkpoints and a per-epoch
//! callback, then [`Training::run`].
//!
//! ```no_run
//! # fn main() -> Result<(), gaitcast_models::ModelError> {
//! use gaitcast_models::{Architecture, TcnConfig, TrainConfig, Training, split_validation};
//! let seqs = gaitcast_data::synth::generate(&Default::default()).expect("synthetic data");
//! let all: Vec<_> = seqs.iter().collect();
//! let (fit, val) = split_validation("synthetic", &all, 1, 0)?;
//! let features = vec!["left_thigh_angle".to_string(), "right_thigh_angle".to_string()];
//! let arch = Architecture::Tcn(TcnConfig::new(features.len()));
//! let cfg = TrainConfig::new();
//! let outcome = Training::new(&arch, &features, &fit, &val, &cfg).run()?;
//! println!("best epoch {:?}", outcome.log.best_epoch);
//! let probs = outcome.model.predict_sequence(&seqs[0])?; // [t][121][3]
//! // A day later: continue from it on new data, printing every epoch.
//! let tuned = Training::new(&arch, &features, &fit, &val, &cfg.clone().with_lr(5e-4))
//!     .from(&outcome.model)
//!     .progress(&mut |e| println!("epoch {}: {:.4}", e.epoch, e.train_loss))
//!     .run()?;
//! # let _ = (probs, tuned); Ok(()) }
//! ```
//!
//! The module is cut by concern: [`config`](self::TrainConfig) (the settings and the compute
//! device), the log, summary and fit check, the validation splits, one training's steps from
//! its request to its outcome (`run`, private), the epochs' loop (`fit`, private) and the
//! optimiser steps it drives (`stepper`, private), and the checkpoints.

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
mod run;
mod split;
mod stepper;
mod summary;

pub use checkpoint::Checkpoints;
use checkpoint::{BlobReader, Blobs, KeyInputs, State, f32_bytes, f32s};
pub use config::{ComputeDevice, TrainConfig, TrainKernel};
pub use split::{split_validation, split_validation_share};
pub use summary::{
    EpochLog, FineTuneStart, FitCheck, LEARNED_LOSS_RATIO, LEARNED_VAL_AUROC, StartEval, TrainLog,
    TrainingSummary,
};

use summary::chance_loss;

/// A trained model and its log.
#[derive(Debug, Clone)]
pub struct TrainOutcome {
    pub model: TrainedModel,
    pub log: TrainLog,
}

/// One training: a network of `arch` reading `features`, trained on `train` with early
/// stopping on `val` (which may be empty) under `cfg`; [`Training::run`] trains it.
///
/// - **From scratch** (the default): a fresh initialisation from `cfg.seed`, the input
///   normalisation fitted on `train`.
/// - **Fine-tuning** ([`Training::from`]): training as from scratch, but from the starting
///   model's weights and with its input normalisation, which is kept, not refitted. `arch` and
///   `features` must be the starting model's, and its classes the data's (an error otherwise),
///   so a caller states what it expects to continue; the sequences must be sampled at its rate.
///   AdamW's state starts fresh. With validation sequences, the starting weights count as
///   epoch 0: they are returned when no epoch beats them. `cfg` may have 0 epochs or a learning
///   rate of 0, which return the starting weights (plain training refuses both).
/// - **Checkpoints** ([`Training::checkpoints`]): a checkpoint after every epoch, and a
///   training that was interrupted continues from the one there: the outcome is the
///   uninterrupted training's, bit for bit (the log's `seconds` aside). See [`Checkpoints`].
/// - **Progress** ([`Training::progress`]): called with every epoch's log line, after the
///   epoch's checkpoint.
/// - **Pause** ([`Training::pause_after`]): stop after an epoch as an interruption would, to be
///   continued from its checkpoint.
///
/// Deterministic for `cfg.seed`, fine-tune or not.
pub struct Training<'a, 'c> {
    arch: &'a Architecture,
    features: &'a [String],
    train: &'a [&'a Sequence],
    val: &'a [&'a Sequence],
    cfg: &'a TrainConfig,
    start: Option<&'a TrainedModel>,
    checkpoints: Option<&'a mut Checkpoints<'c>>,
    progress: Option<&'a mut dyn FnMut(&EpochLog)>,
    pause_after: Option<usize>,
}

impl<'a, 'c> Training<'a, 'c> {
    /// A training from scratch, without checkpoints or progress calls.
    pub fn new(
        arch: &'a Architecture,
        features: &'a [String],
        train: &'a [&'a Sequence],
        val: &'a [&'a Sequence],
        cfg: &'a TrainConfig,
    ) -> Self {
        Self {
            arch,
            features,
            train,
            val,
            cfg,
            start: None,
            checkpoints: None,
            progress: None,
            pause_after: None,
        }
    }

    /// Fine-tunes `start` instead (`None`: from scratch); see [`Training`].
    pub fn from(mut self, start: impl Into<Option<&'a TrainedModel>>) -> Self {
        self.start = start.into();
        self
    }

    /// Checkpoints after every epoch in `checkpoints` (`None`: none); see [`Training`].
    pub fn checkpoints(mut self, checkpoints: impl Into<Option<&'a mut Checkpoints<'c>>>) -> Self {
        self.checkpoints = checkpoints.into();
        self
    }

    /// Stops after epoch `epoch` (when the training has not ended before), as an interruption
    /// would: the checkpoint of that epoch is written and the log says `paused`; the same
    /// training run again (without a pause, or a later one) continues from it, bit for bit as if
    /// it had never paused. Not part of the checkpoint key. What successive halving trains to
    /// each rung with. `None`: no pause.
    pub fn pause_after(mut self, epoch: impl Into<Option<usize>>) -> Self {
        self.pause_after = epoch.into();
        self
    }

    /// Calls `progress` after every epoch.
    pub fn progress(mut self, progress: &'a mut dyn FnMut(&EpochLog)) -> Self {
        self.progress = Some(progress);
        self
    }

    /// Trains: the best epoch's model (a fine-tune's starting weights when no epoch beats
    /// them) and the log.
    pub fn run(self) -> Result<TrainOutcome> {
        if let Some(start) = self.start {
            self.check_start(start)?;
        }
        run::run(self)
    }

    /// That a fine-tune continues `start` as it was trained: same architecture, features,
    /// classes and sampling rate.
    fn check_start(&self, start: &TrainedModel) -> Result<()> {
        let (arch, features) = (self.arch, self.features);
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
        if let Some(s) = self
            .train
            .iter()
            .chain(self.val)
            .find(|s| s.rate_hz != meta.rate_hz)
        {
            return Err(ModelError::Input(format!(
                "cannot fine-tune: sequence {} is sampled at {} Hz, the starting model at {} Hz",
                s.id, s.rate_hz, meta.rate_hz
            )));
        }
        Ok(())
    }
}

#[cfg(test)]
mod checkpoint_tests;
#[cfg(test)]
mod fine_tune_tests;
#[cfg(test)]
mod tests;
