//! Model entries: `models: { <name>: { arch: tcn | transformer | random-forest, … } }`.
//!
//! `arch` selects the parameter struct, so a model is read in two steps: the `arch` key first,
//! then the remaining keys into that architecture's raw struct (`deny_unknown_fields`, every
//! field defaulted to the paper's value). serde's internally tagged enums would do this in one
//! step, but they buffer the mapping and lose the field path of every error inside it.
//!
//! The validated types ([`TcnSpec`], [`TransformerSpec`], [`ForestSpec`]) hold checked values.
//! Their canonical form ([`ModelSpec::to_json`]) is written out key by key, so that renaming a
//! Rust field cannot change a run id; it is also the form sweeps are applied to, and it reads
//! back as the same spec (a tested round trip).
//!
//! Defaults are the paper's (Sec. IV-E): TCN channels 16, 32, 64, kernel 5, dilations 1, 2, 4
//! (receptive field 57); Random Forest 100 trees over a 60-sample window, min-samples-leaf 5,
//! the six statistics first, last, min, max, mean, std per signal. The Transformer is sized to
//! roughly the TCN's parameter count. Training defaults are the models crate's `TrainConfig`
//! (AdamW, lr 1e-3, weight decay 1e-2, crops of 512 steps in batches of 32, at most 30 epochs
//! with early stopping after 5 on one held-out user; the per-window Transformer: crops of 64,
//! batches of 8; the banded one the TCN's), so that a spec maps onto it field by field.
//!
//! The Transformer's `design` (`per-window`, the default, or `banded`) is written into the
//! canonical form only when it is `banded`, so specs written before the key existed keep their
//! run ids; with `design: banded`, `batch` and `crop` default to the TCN's 32 and 512 and
//! `decoder-layers` to 1.
//!
//! The TCN's `train-kernel` (`fused`, the default, or `burn`: the models crate's
//! `TrainKernel`) is likewise written only when it is `burn`: the two kernels train the same
//! network from the same seed and differ only by float rounding, so the default keeps the ids
//! of specs written before the key existed, and `burn` gets runs of its own.
//!
//! The validated types live here; [`ModelSpec::to_json`] (the canonical form) in `canonical`,
//! and [`ModelSpec::parse`](ModelSpec) with the raw structs and their checks in `raw`.

use serde::Deserialize;
use std::fmt;

mod canonical;
mod raw;
#[cfg(test)]
mod tests;

pub(crate) use raw::describe;

/// The architectures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Arch {
    Tcn,
    Transformer,
    RandomForest,
}

impl Arch {
    pub const ALL: [Arch; 3] = [Arch::Tcn, Arch::Transformer, Arch::RandomForest];

    /// The name used in YAML.
    pub fn name(self) -> &'static str {
        match self {
            Arch::Tcn => "tcn",
            Arch::Transformer => "transformer",
            Arch::RandomForest => "random-forest",
        }
    }

    fn parse(s: &str) -> Option<Arch> {
        Arch::ALL.into_iter().find(|a| a.name() == s)
    }
}

impl fmt::Display for Arch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Training settings shared by the two networks (the models crate's `TrainConfig`).
#[derive(Debug, Clone, PartialEq)]
pub struct Training {
    /// AdamW learning rate, > 0.
    pub lr: f64,
    /// AdamW's decoupled weight decay, >= 0.
    pub weight_decay: f64,
    /// Upper bound on epochs.
    pub epochs: usize,
    /// Crops per optimiser step.
    pub batch: usize,
    /// Steps scored per training crop (each crop also feeds M steps of history).
    pub crop: usize,
    /// Cap on optimiser steps per epoch; `None` covers every crop.
    pub max_steps_per_epoch: Option<usize>,
    /// Clip each parameter's gradient to this L2 norm; `None` does not clip.
    pub grad_clip: Option<f64>,
    /// What is held out of the training users for early stopping.
    pub validation: Validation,
    /// Epochs that always run; only an epoch from this one on may be kept (1: every epoch).
    pub min_epochs: usize,
    /// Epochs without a validation improvement of at least `min_delta` before stopping.
    pub patience: usize,
    pub min_delta: f64,
    pub augment: Augment,
}

/// What a network's training holds out of its training users for early stopping.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Validation {
    /// Nothing: every epoch runs and the last is kept (`validation: none`, or `val-users: 0`).
    None,
    /// `count` whole training users, drawn by the seed (`validation: { users: 1 }`, or the
    /// older `val-users: 1`). One drawn user decides when every fold stops: fragile when that
    /// user is unusual.
    Users(usize),
    /// A share of every training user's sequences, drawn by the seed per user
    /// (`validation: { share: 0.2 }`); the validation loss is averaged per user, so the
    /// stopping point represents the training population.
    Share(f64),
}

impl Validation {
    /// Whether the validation loss is averaged per user (always, except over one user or
    /// none, where it makes no difference; kept off there so older runs keep their results).
    pub fn loss_per_user(&self) -> bool {
        match self {
            Validation::None => false,
            Validation::Users(n) => *n > 1,
            Validation::Share(_) => true,
        }
    }

    /// In words, for model cards.
    pub fn describe(&self) -> String {
        match self {
            Validation::None => "none".into(),
            Validation::Users(1) => "one whole training user, drawn by the seed".into(),
            Validation::Users(n) => format!("{n} whole training users, drawn by the seed"),
            Validation::Share(s) => format!(
                "{:.0} % of every training user's sequences (at least one of a user with two or \
                 more), drawn by the seed",
                s * 100.0
            ),
        }
    }
}

/// Training-time augmentation; zeros switch it off.
#[derive(Debug, Clone, PartialEq)]
pub struct Augment {
    /// Half-range of a random angle offset per crop and feature, in degrees.
    pub offset_deg: f64,
    /// Half-range of a random gain around 1 per crop and feature (0.1 = ±10 %), in [0, 1).
    pub gain: f64,
}

impl Training {
    /// The TCN's defaults.
    pub fn tcn() -> Self {
        Self {
            lr: 1e-3,
            weight_decay: 1e-2,
            epochs: 30,
            batch: 32,
            crop: 512,
            max_steps_per_epoch: None,
            grad_clip: None,
            validation: Validation::Users(1),
            min_epochs: 1,
            patience: 5,
            min_delta: 0.0,
            augment: Augment {
                offset_deg: 0.0,
                gain: 0.0,
            },
        }
    }

    /// The per-window Transformer's defaults: it encodes one input window per step, so
    /// shorter crops and smaller batches. The banded design takes [`Training::tcn`]'s.
    pub fn transformer() -> Self {
        Self {
            batch: 8,
            crop: 64,
            ..Self::tcn()
        }
    }
}

/// The causal TCN (Sec. IV-E).
#[derive(Debug, Clone, PartialEq)]
pub struct TcnSpec {
    /// Output channels of each residual block.
    pub channels: Vec<usize>,
    pub kernel: usize,
    /// One dilation per residual block.
    pub dilations: Vec<usize>,
    pub dropout: f64,
    pub weight_norm: bool,
    /// `train-kernel: fused | burn`: how a training step is computed.
    pub train_kernel: TrainKernel,
    pub training: Training,
}

impl Default for TcnSpec {
    fn default() -> Self {
        Self {
            channels: vec![16, 32, 64],
            kernel: 5,
            dilations: vec![1, 2, 4],
            dropout: 0.1,
            weight_norm: false,
            train_kernel: TrainKernel::default(),
            training: Training::tcn(),
        }
    }
}

/// How a TCN's training step is computed (the models crate's `TrainKernel`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TrainKernel {
    /// The fused step over plain buffers (the default).
    #[default]
    Fused,
    /// burn's autodiff: the reference the fused step is checked against.
    Burn,
}

impl TrainKernel {
    pub const ALL: [TrainKernel; 2] = [TrainKernel::Fused, TrainKernel::Burn];

    /// The name used in YAML.
    pub fn name(self) -> &'static str {
        match self {
            TrainKernel::Fused => "fused",
            TrainKernel::Burn => "burn",
        }
    }

    pub(crate) fn parse(s: &str) -> Option<TrainKernel> {
        Self::ALL.into_iter().find(|k| k.name() == s)
    }
}

impl TcnSpec {
    /// M + 1 = 1 + 2·(k − 1)·Σ dilations (two convolutions per block): 57 for the defaults.
    pub fn receptive_field(&self) -> usize {
        1 + 2 * (self.kernel - 1) * self.dilations.iter().sum::<usize>()
    }
}

/// How the Transformer computes its steps (the models crate's `TransformerDesign`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TransformerDesign {
    /// Every step encodes its own input window (the original design; the default, so that a
    /// spec written before `design` existed keeps its meaning and its run ids).
    #[default]
    PerWindow,
    /// Causal banded attention over the whole crop, shared by neighbouring steps; trains at
    /// the TCN's batch and crop by default.
    Banded,
}

impl TransformerDesign {
    pub const ALL: [TransformerDesign; 2] =
        [TransformerDesign::PerWindow, TransformerDesign::Banded];

    /// The name used in YAML.
    pub fn name(self) -> &'static str {
        match self {
            TransformerDesign::PerWindow => "per-window",
            TransformerDesign::Banded => "banded",
        }
    }

    pub(crate) fn parse(s: &str) -> Option<TransformerDesign> {
        Self::ALL.into_iter().find(|d| d.name() == s)
    }
}

/// The encoder–decoder Transformer, a drop-in replacement of the TCN (Sec. IV-E).
#[derive(Debug, Clone, PartialEq)]
pub struct TransformerSpec {
    /// `design: per-window | banded`.
    pub design: TransformerDesign,
    /// `train-kernel: fused | burn`: the banded design with one decoder layer computes its
    /// whole training step by hand under `fused`; every other Transformer trains through burn
    /// whatever this says.
    pub train_kernel: TrainKernel,
    pub d_model: usize,
    pub heads: usize,
    pub encoder_layers: usize,
    pub decoder_layers: usize,
    /// Width of the feed-forward layers.
    pub feedforward: usize,
    pub dropout: f64,
    /// M + 1, the input samples encoded per step (the TCN's receptive field by default).
    pub input_window: usize,
    pub training: Training,
}

impl Default for TransformerSpec {
    fn default() -> Self {
        Self {
            design: TransformerDesign::PerWindow,
            train_kernel: TrainKernel::default(),
            d_model: 32,
            heads: 4,
            encoder_layers: 2,
            decoder_layers: 2,
            feedforward: 128,
            dropout: 0.1,
            input_window: 57,
            training: Training::transformer(),
        }
    }
}

/// A per-signal statistic of the Random Forest's input window.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WindowStat {
    First,
    Last,
    Min,
    Max,
    Mean,
    Std,
}

impl WindowStat {
    pub const ALL: [WindowStat; 6] = [
        WindowStat::First,
        WindowStat::Last,
        WindowStat::Min,
        WindowStat::Max,
        WindowStat::Mean,
        WindowStat::Std,
    ];

    pub fn name(self) -> &'static str {
        match self {
            WindowStat::First => "first",
            WindowStat::Last => "last",
            WindowStat::Min => "min",
            WindowStat::Max => "max",
            WindowStat::Mean => "mean",
            WindowStat::Std => "std",
        }
    }
}

/// Features tried at each split of a Random Forest, as the experiment YAML states it
/// (`sqrt | log2 | all | <n>`, read by `RawMaxFeatures`, its canonical form written by
/// [`ModelSpec::to_json`], both by hand). The forest has its own type
/// (`gaitcast_models::forest::MaxFeatures`, which computes the count); the runner converts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MaxFeatures {
    /// `max(1, ⌊√n_features⌋)`, scikit-learn's default for classifiers.
    Sqrt,
    /// `max(1, ⌊log2 n_features⌋)`.
    Log2,
    /// Every feature (plain bagged CART).
    All,
    /// A fixed number, at most `n_features`.
    Count(usize),
}

/// The Random Forest baseline over handcrafted window features (Sec. IV-E); it estimates the
/// current step only (offset 0).
#[derive(Debug, Clone, PartialEq)]
pub struct ForestSpec {
    pub trees: usize,
    /// Input window in samples.
    pub window: usize,
    pub min_samples_leaf: usize,
    pub min_samples_split: usize,
    /// `None` grows trees until the other rules stop.
    pub max_depth: Option<usize>,
    pub max_features: MaxFeatures,
    pub bootstrap: bool,
    /// Statistics per signal, in this order.
    pub features: Vec<WindowStat>,
}

impl Default for ForestSpec {
    fn default() -> Self {
        Self {
            trees: 100,
            window: 60,
            min_samples_leaf: 5,
            min_samples_split: 2,
            max_depth: None,
            max_features: MaxFeatures::Sqrt,
            bootstrap: true,
            features: WindowStat::ALL.to_vec(),
        }
    }
}

/// A checked model configuration.
#[derive(Debug, Clone, PartialEq)]
pub enum ModelSpec {
    Tcn(TcnSpec),
    Transformer(TransformerSpec),
    RandomForest(ForestSpec),
}

impl ModelSpec {
    /// The paper's configuration of `arch`.
    pub fn default_for(arch: Arch) -> ModelSpec {
        match arch {
            Arch::Tcn => ModelSpec::Tcn(TcnSpec::default()),
            Arch::Transformer => ModelSpec::Transformer(TransformerSpec::default()),
            Arch::RandomForest => ModelSpec::RandomForest(ForestSpec::default()),
        }
    }

    pub fn arch(&self) -> Arch {
        match self {
            ModelSpec::Tcn(_) => Arch::Tcn,
            ModelSpec::Transformer(_) => Arch::Transformer,
            ModelSpec::RandomForest(_) => Arch::RandomForest,
        }
    }

    /// M + 1: the input samples one estimate depends on.
    pub fn input_window(&self) -> usize {
        match self {
            ModelSpec::Tcn(t) => t.receptive_field(),
            ModelSpec::Transformer(t) => t.input_window,
            ModelSpec::RandomForest(f) => f.window,
        }
    }

    /// Whether the model estimates the whole target window (the RF only offset 0).
    pub fn estimates_target_window(&self) -> bool {
        !matches!(self, ModelSpec::RandomForest(_))
    }

    /// The training settings of a network; `None` for the forest.
    pub fn training(&self) -> Option<&Training> {
        match self {
            ModelSpec::Tcn(t) => Some(&t.training),
            ModelSpec::Transformer(t) => Some(&t.training),
            ModelSpec::RandomForest(_) => None,
        }
    }
}
