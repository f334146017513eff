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
//! with early stopping after 5 on one held-out user; the Transformer: crops of 64, batches
//! of 8), so that a spec maps onto it field by field.

use crate::check;
use crate::de::from_value;
use crate::error::Problems;
use crate::path::FieldPath;
use serde::Deserialize;
use serde_json::{Value as Json, json};
use serde_yaml::Value as Yaml;
use std::fmt;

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

    /// The Transformer's defaults: it encodes one input window per step, so shorter crops
    /// and smaller batches.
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
            training: Training::tcn(),
        }
    }
}

impl TcnSpec {
    /// M + 1 = 1 + 2·(k − 1)·Σ dilations (two convolutions per block): 57 for the defaults.
    pub fn receptive_field(&self) -> usize {
        1 + 2 * (self.kernel - 1) * self.dilations.iter().sum::<usize>()
    }
}

/// The encoder–decoder Transformer, a drop-in replacement of the TCN (Sec. IV-E).
#[derive(Debug, Clone, PartialEq)]
pub struct TransformerSpec {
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

/// Features tried at each split of a Random Forest. The one definition of this setting: the
/// models crate's forest uses this type (serialised in its `forest.json` as `"sqrt"`, `"log2"`,
/// `"all"` or `{"count": n}`); the spec's YAML form (`sqrt | log2 | all | <n>`) is read by
/// `RawMaxFeatures` and its canonical form written by [`ModelSpec::to_json`], both by hand.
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

impl MaxFeatures {
    /// The number of features for `n_features` columns, before the range check.
    pub fn count(self, n_features: usize) -> usize {
        match self {
            MaxFeatures::Sqrt => ((n_features as f64).sqrt().floor() as usize).max(1),
            MaxFeatures::Log2 => ((n_features as f64).log2().floor() as usize).max(1),
            MaxFeatures::All => n_features,
            MaxFeatures::Count(k) => k,
        }
    }

    /// [`count`](Self::count) when it is in `1..=n_features`.
    pub fn resolve(self, n_features: usize) -> Option<usize> {
        let k = self.count(n_features);
        (1..=n_features).contains(&k).then_some(k)
    }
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

    /// The canonical form: every parameter, defaults filled in, `arch` included.
    pub fn to_json(&self) -> Json {
        match self {
            ModelSpec::Tcn(t) => {
                let mut m = json!({
                    "arch": "tcn",
                    "channels": t.channels,
                    "kernel": t.kernel,
                    "dilations": t.dilations,
                    "dropout": t.dropout,
                    "weight-norm": t.weight_norm,
                });
                training_json(&t.training, &mut m);
                m
            }
            ModelSpec::Transformer(t) => {
                let mut m = json!({
                    "arch": "transformer",
                    "d-model": t.d_model,
                    "heads": t.heads,
                    "encoder-layers": t.encoder_layers,
                    "decoder-layers": t.decoder_layers,
                    "feedforward": t.feedforward,
                    "dropout": t.dropout,
                    "input-window": t.input_window,
                });
                training_json(&t.training, &mut m);
                m
            }
            ModelSpec::RandomForest(f) => json!({
                "arch": "random-forest",
                "trees": f.trees,
                "window": f.window,
                "min-samples-leaf": f.min_samples_leaf,
                "min-samples-split": f.min_samples_split,
                "max-depth": f.max_depth,
                "max-features": match f.max_features {
                    MaxFeatures::Sqrt => json!("sqrt"),
                    MaxFeatures::Log2 => json!("log2"),
                    MaxFeatures::All => json!("all"),
                    MaxFeatures::Count(n) => json!(n),
                },
                "bootstrap": f.bootstrap,
                "features": f.features.iter().map(|s| s.name()).collect::<Vec<_>>(),
            }),
        }
    }

    /// Reads and checks one model entry (a mapping with `arch`). Problem paths are relative to
    /// the entry.
    pub(crate) fn parse(value: &Yaml) -> Result<ModelSpec, Problems> {
        let mut p = Problems::default();
        let root = FieldPath::root();
        let Yaml::Mapping(map) = value else {
            p.push(
                root,
                "a model must be a mapping with `arch` and its parameters".to_string(),
            );
            return Err(p);
        };
        let mut rest = map.clone();
        let arch = match rest.remove("arch") {
            None => {
                p.push(
                    root,
                    "missing field `arch` (one of `tcn`, `transformer`, `random-forest`)",
                );
                return Err(p);
            }
            Some(Yaml::String(s)) => match Arch::parse(&s) {
                Some(a) => a,
                None => {
                    p.push(
                        root.key("arch"),
                        format!(
                            "unknown arch `{s}`, expected one of `tcn`, `transformer`, `random-forest`"
                        ),
                    );
                    return Err(p);
                }
            },
            Some(other) => {
                p.push(
                    root.key("arch"),
                    format!(
                        "arch must be one of `tcn`, `transformer`, `random-forest`, got {}",
                        describe(&other)
                    ),
                );
                return Err(p);
            }
        };
        let body = Yaml::Mapping(rest);
        let spec = match arch {
            Arch::Tcn => from_value::<RawTcn>(body, &root).map(|r| ModelSpec::Tcn(r.check(&mut p))),
            Arch::Transformer => from_value::<RawTransformer>(body, &root)
                .map(|r| ModelSpec::Transformer(r.check(&mut p))),
            Arch::RandomForest => from_value::<RawForest>(body, &root)
                .map(|r| ModelSpec::RandomForest(r.check(&mut p))),
        };
        match spec {
            Err((path, message)) => {
                p.push(path, message);
                Err(p)
            }
            Ok(_) if !p.is_empty() => Err(p),
            Ok(spec) => Ok(spec),
        }
    }
}

fn training_json(t: &Training, m: &mut Json) {
    if let Json::Object(m) = m {
        m.insert("lr".into(), json!(t.lr));
        m.insert("weight-decay".into(), json!(t.weight_decay));
        m.insert("epochs".into(), json!(t.epochs));
        m.insert("batch".into(), json!(t.batch));
        m.insert("crop".into(), json!(t.crop));
        m.insert("max-steps-per-epoch".into(), json!(t.max_steps_per_epoch));
        m.insert("grad-clip".into(), json!(t.grad_clip));
        // Written so that a spec that says what it said before this key existed keeps its ids.
        match t.validation {
            Validation::None => {
                m.insert("val-users".into(), json!(0));
            }
            Validation::Users(n) => {
                m.insert("val-users".into(), json!(n));
                if t.validation.loss_per_user() {
                    m.insert("val-loss".into(), json!("per-user"));
                }
            }
            Validation::Share(share) => {
                m.insert("validation".into(), json!({ "share": share }));
            }
        }
        if t.min_epochs > 1 {
            m.insert("min-epochs".into(), json!(t.min_epochs));
        }
        m.insert("patience".into(), json!(t.patience));
        m.insert("min-delta".into(), json!(t.min_delta));
        m.insert(
            "augment".into(),
            json!({"offset-deg": t.augment.offset_deg, "gain": t.augment.gain}),
        );
    }
}

/// A short description of a YAML value for messages.
pub(crate) fn describe(v: &Yaml) -> String {
    match v {
        Yaml::Null => "null".into(),
        Yaml::Bool(b) => format!("`{b}`"),
        Yaml::Number(n) => format!("`{n}`"),
        Yaml::String(s) => format!("`{s}`"),
        Yaml::Sequence(_) => "a list".into(),
        Yaml::Mapping(_) => "a mapping".into(),
        Yaml::Tagged(t) => format!("a value tagged {}", t.tag),
    }
}

// ---- raw structs -----------------------------------------------------------------------------

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
struct RawAugment {
    offset_deg: f64,
    gain: f64,
}

impl Default for RawAugment {
    fn default() -> Self {
        let a = Training::tcn().augment;
        Self {
            offset_deg: a.offset_deg,
            gain: a.gain,
        }
    }
}

/// A network's raw struct: its own fields, then the training fields both networks share
/// (written out per struct because `#[serde(flatten)]` defeats `deny_unknown_fields`).
macro_rules! raw_network {
    ($name:ident { $($field:ident : $ty:ty),* $(,)? }) => {
        #[derive(Debug, Clone, Deserialize)]
        #[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
        struct $name {
            $($field: $ty,)*
            lr: f64,
            weight_decay: f64,
            epochs: i64,
            batch: i64,
            crop: i64,
            max_steps_per_epoch: Option<i64>,
            grad_clip: Option<f64>,
            val_users: Option<i64>,
            validation: Option<Yaml>,
            min_epochs: i64,
            patience: i64,
            min_delta: f64,
            augment: RawAugment,
        }

        impl $name {
            /// The raw form of a checked spec's fields (for the defaults).
            #[allow(clippy::too_many_arguments)]
            fn build($($field: $ty,)* t: &Training) -> Self {
                Self {
                    $($field,)*
                    lr: t.lr,
                    weight_decay: t.weight_decay,
                    epochs: t.epochs as i64,
                    batch: t.batch as i64,
                    crop: t.crop as i64,
                    max_steps_per_epoch: t.max_steps_per_epoch.map(|x| x as i64),
                    grad_clip: t.grad_clip,
                    val_users: None,
                    validation: None,
                    min_epochs: t.min_epochs as i64,
                    patience: t.patience as i64,
                    min_delta: t.min_delta,
                    augment: RawAugment {
                        offset_deg: t.augment.offset_deg,
                        gain: t.augment.gain,
                    },
                }
            }

            fn check_training(&self, p: &mut Problems) -> Training {
                let r = FieldPath::root();
                let lr = check::positive(p, &r.key("lr"), "lr", self.lr);
                let weight_decay = check::non_negative(
                    p,
                    &r.key("weight-decay"),
                    "weight-decay",
                    self.weight_decay,
                );
                let epochs = check::at_least(p, &r.key("epochs"), "epochs", self.epochs, 1);
                let batch = check::at_least(p, &r.key("batch"), "batch", self.batch, 1);
                let crop = check::at_least(p, &r.key("crop"), "crop", self.crop, 1);
                let max_steps_per_epoch = check::optional_at_least(
                    p,
                    &r.key("max-steps-per-epoch"),
                    "max-steps-per-epoch",
                    self.max_steps_per_epoch,
                    1,
                );
                let grad_clip = self
                    .grad_clip
                    .map(|g| check::positive(p, &r.key("grad-clip"), "grad-clip", g));
                let validation = check_validation(p, &r, self.val_users, self.validation.as_ref());
                let min_epochs =
                    check::at_least(p, &r.key("min-epochs"), "min-epochs", self.min_epochs, 1);
                if min_epochs > epochs && epochs >= 1 {
                    p.push(
                        r.key("min-epochs"),
                        format!("min-epochs = {min_epochs} exceeds epochs = {epochs}"),
                    );
                }
                let patience =
                    check::at_least(p, &r.key("patience"), "patience", self.patience, 1);
                let min_delta =
                    check::non_negative(p, &r.key("min-delta"), "min-delta", self.min_delta);
                let a = r.key("augment");
                let offset_deg = check::non_negative(
                    p,
                    &a.key("offset-deg"),
                    "augment.offset-deg",
                    self.augment.offset_deg,
                );
                let gain =
                    check::probability(p, &a.key("gain"), "augment.gain", self.augment.gain);
                Training {
                    lr,
                    weight_decay,
                    epochs,
                    batch,
                    crop,
                    max_steps_per_epoch,
                    grad_clip,
                    validation,
                    min_epochs,
                    patience,
                    min_delta,
                    augment: Augment { offset_deg, gain },
                }
            }
        }
    };
}

raw_network!(RawTcn {
    channels: Vec<i64>,
    kernel: i64,
    dilations: Vec<i64>,
    dropout: f64,
    weight_norm: bool,
});

raw_network!(RawTransformer {
    d_model: i64,
    heads: i64,
    encoder_layers: i64,
    decoder_layers: i64,
    feedforward: i64,
    dropout: f64,
    input_window: i64,
});

/// `validation:` (`none`, `{ users: N }`, `{ share: S }`) or the older `val-users: N`, not both.
fn check_validation(
    p: &mut Problems,
    r: &FieldPath,
    val_users: Option<i64>,
    validation: Option<&Yaml>,
) -> Validation {
    let users = |p: &mut Problems, path: &FieldPath, name: &str, n: i64| match check::at_least(
        p, path, name, n, 0,
    ) {
        0 => Validation::None,
        n => Validation::Users(n),
    };
    let default = Training::tcn().validation;
    match (val_users, validation) {
        (None, None) => default,
        (Some(_), Some(_)) => {
            p.push(
                r.key("validation"),
                "give `validation` or the older `val-users`, not both",
            );
            default
        }
        (Some(n), None) => users(p, &r.key("val-users"), "val-users", n),
        (None, Some(v)) => {
            let at = r.key("validation");
            let expected = "expected `none`, `{ users: N }` or `{ share: S }` with S in (0, 1)";
            match v {
                Yaml::String(w) if w == "none" => Validation::None,
                Yaml::Mapping(m) if m.len() == 1 => {
                    let (k, value) = m.iter().next().expect("one entry");
                    match (k.as_str(), value) {
                        (Some("users"), Yaml::Number(n)) if n.as_i64().is_some() => users(
                            p,
                            &at.key("users"),
                            "validation.users",
                            n.as_i64().unwrap_or(0),
                        ),
                        (Some("share"), Yaml::Number(n)) => {
                            let share = n.as_f64().unwrap_or(f64::NAN);
                            if share > 0.0 && share < 1.0 {
                                Validation::Share(share)
                            } else {
                                p.push(
                                    at.key("share"),
                                    format!("validation.share must be in (0, 1), got {share}"),
                                );
                                default
                            }
                        }
                        _ => {
                            p.push(at, format!("{expected}, got {}", describe(v)));
                            default
                        }
                    }
                }
                other => {
                    p.push(at, format!("{expected}, got {}", describe(other)));
                    default
                }
            }
        }
    }
}

fn counts(v: &[usize]) -> Vec<i64> {
    v.iter().map(|&x| x as i64).collect()
}

impl Default for RawTcn {
    fn default() -> Self {
        let d = TcnSpec::default();
        RawTcn::build(
            counts(&d.channels),
            d.kernel as i64,
            counts(&d.dilations),
            d.dropout,
            d.weight_norm,
            &d.training,
        )
    }
}

impl Default for RawTransformer {
    fn default() -> Self {
        let d = TransformerSpec::default();
        RawTransformer::build(
            d.d_model as i64,
            d.heads as i64,
            d.encoder_layers as i64,
            d.decoder_layers as i64,
            d.feedforward as i64,
            d.dropout,
            d.input_window as i64,
            &d.training,
        )
    }
}

/// Checks a list of positive integers, naming entries `name[i]`.
fn positive_list(p: &mut Problems, name: &str, v: &[i64]) -> Vec<usize> {
    let path = FieldPath::root().key(name);
    if v.is_empty() {
        p.push(path.clone(), format!("{name} must not be empty"));
    }
    v.iter()
        .enumerate()
        .map(|(i, &x)| check::at_least(p, &path.index(i), &format!("{name}[{i}]"), x, 1))
        .collect()
}

impl RawTcn {
    fn check(self, p: &mut Problems) -> TcnSpec {
        let r = FieldPath::root();
        let channels = positive_list(p, "channels", &self.channels);
        let kernel = check::at_least(p, &r.key("kernel"), "kernel", self.kernel, 1);
        let dilations = positive_list(p, "dilations", &self.dilations);
        if !channels.is_empty() && !dilations.is_empty() && dilations.len() != channels.len() {
            p.push(
                r.key("dilations"),
                format!(
                    "dilations has {} entries but channels has {} (one dilation per residual block)",
                    dilations.len(),
                    channels.len()
                ),
            );
        }
        let dropout = check::probability(p, &r.key("dropout"), "dropout", self.dropout);
        let training = self.check_training(p);
        TcnSpec {
            channels,
            kernel,
            dilations,
            dropout,
            weight_norm: self.weight_norm,
            training,
        }
    }
}

impl RawTransformer {
    fn check(self, p: &mut Problems) -> TransformerSpec {
        let r = FieldPath::root();
        let d_model = check::at_least(p, &r.key("d-model"), "d-model", self.d_model, 1);
        let heads = check::at_least(p, &r.key("heads"), "heads", self.heads, 1);
        if d_model > 0 && heads > 0 && !d_model.is_multiple_of(heads) {
            p.push(
                r.key("heads"),
                format!("d-model ({d_model}) must be a multiple of heads ({heads})"),
            );
        }
        let encoder_layers = check::at_least(
            p,
            &r.key("encoder-layers"),
            "encoder-layers",
            self.encoder_layers,
            1,
        );
        let decoder_layers = check::at_least(
            p,
            &r.key("decoder-layers"),
            "decoder-layers",
            self.decoder_layers,
            1,
        );
        let feedforward =
            check::at_least(p, &r.key("feedforward"), "feedforward", self.feedforward, 1);
        let dropout = check::probability(p, &r.key("dropout"), "dropout", self.dropout);
        let input_window = check::at_least(
            p,
            &r.key("input-window"),
            "input-window",
            self.input_window,
            1,
        );
        let training = self.check_training(p);
        TransformerSpec {
            d_model,
            heads,
            encoder_layers,
            decoder_layers,
            feedforward,
            dropout,
            input_window,
            training,
        }
    }
}

/// `max-features`: `sqrt`, `log2`, `all` or a count.
#[derive(Debug, Clone)]
enum RawMaxFeatures {
    Named(String),
    Count(i64),
}

impl<'de> Deserialize<'de> for RawMaxFeatures {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = RawMaxFeatures;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("`sqrt`, `log2`, `all` or a number of features")
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Self::Value, E> {
                Ok(RawMaxFeatures::Named(v.to_string()))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Self::Value, E> {
                Ok(RawMaxFeatures::Count(v))
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Self::Value, E> {
                Ok(RawMaxFeatures::Count(i64::try_from(v).unwrap_or(i64::MAX)))
            }
        }
        d.deserialize_any(V)
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
struct RawForest {
    trees: i64,
    window: i64,
    min_samples_leaf: i64,
    min_samples_split: i64,
    max_depth: Option<i64>,
    max_features: RawMaxFeatures,
    bootstrap: bool,
    features: Vec<WindowStat>,
}

impl Default for RawForest {
    fn default() -> Self {
        let d = ForestSpec::default();
        Self {
            trees: d.trees as i64,
            window: d.window as i64,
            min_samples_leaf: d.min_samples_leaf as i64,
            min_samples_split: d.min_samples_split as i64,
            max_depth: d.max_depth.map(|x| x as i64),
            max_features: RawMaxFeatures::Named("sqrt".into()),
            bootstrap: d.bootstrap,
            features: d.features,
        }
    }
}

impl RawForest {
    fn check(self, p: &mut Problems) -> ForestSpec {
        let r = FieldPath::root();
        let trees = check::at_least(p, &r.key("trees"), "trees", self.trees, 1);
        let window = check::at_least(p, &r.key("window"), "window", self.window, 1);
        let min_samples_leaf = check::at_least(
            p,
            &r.key("min-samples-leaf"),
            "min-samples-leaf",
            self.min_samples_leaf,
            1,
        );
        let min_samples_split = check::at_least(
            p,
            &r.key("min-samples-split"),
            "min-samples-split",
            self.min_samples_split,
            2,
        );
        let max_depth =
            check::optional_at_least(p, &r.key("max-depth"), "max-depth", self.max_depth, 1);
        let max_features = match self.max_features {
            RawMaxFeatures::Named(s) => match s.as_str() {
                "sqrt" => MaxFeatures::Sqrt,
                "log2" => MaxFeatures::Log2,
                "all" => MaxFeatures::All,
                _ => {
                    p.push(
                        r.key("max-features"),
                        format!("max-features must be `sqrt`, `log2`, `all` or a count, got `{s}`"),
                    );
                    MaxFeatures::Sqrt
                }
            },
            RawMaxFeatures::Count(n) => MaxFeatures::Count(check::at_least(
                p,
                &r.key("max-features"),
                "max-features",
                n,
                1,
            )),
        };
        if self.features.is_empty() {
            p.push(
                r.key("features"),
                "features must list at least one statistic",
            );
        }
        if let Some((i, s)) = check::first_duplicate(&self.features) {
            p.push(
                r.key("features").index(i),
                format!("statistic `{}` is listed twice", s.name()),
            );
        }
        ForestSpec {
            trees,
            window,
            min_samples_leaf,
            min_samples_split,
            max_depth,
            max_features,
            bootstrap: self.bootstrap,
            features: self.features,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(yaml: &str) -> Result<ModelSpec, Vec<(String, String)>> {
        let v: Yaml = serde_yaml::from_str(yaml).expect("yaml");
        ModelSpec::parse(&v).map_err(|p| {
            p.into_vec()
                .into_iter()
                .map(|(path, m)| (path.to_string(), m))
                .collect()
        })
    }

    #[test]
    fn defaults_are_the_papers() {
        let ModelSpec::Tcn(t) = parse("arch: tcn").expect("tcn") else {
            panic!("not a tcn")
        };
        assert_eq!(t, TcnSpec::default());
        assert_eq!(t.channels, vec![16, 32, 64]);
        assert_eq!(t.kernel, 5);
        assert_eq!(t.dilations, vec![1, 2, 4]);
        assert_eq!(t.receptive_field(), 57);
        let ModelSpec::RandomForest(f) = parse("arch: random-forest").expect("rf") else {
            panic!("not a forest")
        };
        assert_eq!((f.trees, f.window, f.min_samples_leaf), (100, 60, 5));
        assert_eq!(f.features, WindowStat::ALL.to_vec());
        assert!(parse("arch: transformer").is_ok());
    }

    #[test]
    fn canonical_form_reads_back_as_the_same_spec() {
        let specs = [
            parse("arch: tcn\nchannels: [8, 8]\ndilations: [1, 3]\ncrop: 200\npatience: 3\nval-users: 0\ngrad-clip: 1.5\nmax-steps-per-epoch: 9\naugment: {gain: 0.1}").expect("tcn"),
            parse("arch: transformer\nd-model: 16\nheads: 2\nlr: 3.0e-4").expect("tf"),
            parse("arch: random-forest\nmax-depth: 12\nmax-features: 4\nfeatures: [mean, std]").expect("rf"),
            parse("arch: random-forest\nmax-features: log2").expect("rf"),
        ];
        for spec in specs {
            let back: Yaml = serde_yaml::to_value(spec.to_json()).expect("to yaml");
            assert_eq!(ModelSpec::parse(&back).expect("reads back"), spec);
        }
    }

    #[test]
    fn impossible_values_are_named() {
        let e = parse("arch: tcn\nkernel: 0\nchannels: []\nlr: 0").expect_err("bad");
        assert!(e.contains(&("kernel".into(), "kernel must be >= 1, got 0".into())));
        assert!(e.contains(&("channels".into(), "channels must not be empty".into())));
        assert!(e.contains(&("lr".into(), "lr must be > 0, got 0".into())));
        let e = parse("arch: tcn\nchannels: [16, 0]\ndilations: [1]").expect_err("bad");
        assert!(e.contains(&(
            "channels[1]".into(),
            "channels[1] must be >= 1, got 0".into()
        )));
        assert!(e.contains(&(
            "dilations".into(),
            "dilations has 1 entries but channels has 2 (one dilation per residual block)".into()
        )));
        let e = parse("arch: transformer\nd-model: 30\nheads: 4").expect_err("bad");
        assert_eq!(
            e,
            vec![(
                "heads".into(),
                "d-model (30) must be a multiple of heads (4)".into()
            )]
        );
        let e = parse("arch: random-forest\nfeatures: [mean, mean]\nmax-features: half")
            .expect_err("bad");
        assert!(e.contains(&(
            "features[1]".into(),
            "statistic `mean` is listed twice".into()
        )));
        let e = parse("arch: tcn\npatience: 0\ncrop: 0\ngrad-clip: -1").expect_err("bad");
        assert_eq!(
            e,
            vec![
                ("crop".into(), "crop must be >= 1, got 0".into()),
                ("grad-clip".into(), "grad-clip must be > 0, got -1".into()),
                ("patience".into(), "patience must be >= 1, got 0".into()),
            ]
        );
    }

    #[test]
    fn arch_problems() {
        assert_eq!(
            parse("kernel: 5").expect_err("no arch"),
            vec![(
                "".into(),
                "missing field `arch` (one of `tcn`, `transformer`, `random-forest`)".into()
            )]
        );
        assert_eq!(
            parse("arch: lstm").expect_err("unknown arch"),
            vec![(
                "arch".into(),
                "unknown arch `lstm`, expected one of `tcn`, `transformer`, `random-forest`".into()
            )]
        );
        let e = parse("arch: random-forest\nkernel: 5").expect_err("tcn field on a forest");
        assert_eq!(e[0].0, "kernel");
        assert!(e[0].1.starts_with("unknown field `kernel`"), "{}", e[0].1);
    }
}
