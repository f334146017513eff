//! Reading a model entry: the `arch` key first, then the remaining keys into that
//! architecture's raw struct (`deny_unknown_fields`, every field defaulted to the paper's value),
//! checked into the validated types with every problem located.

use super::*;
use crate::check;
use crate::de::from_value;
use crate::error::Problems;
use crate::path::FieldPath;
use serde::Deserialize;
use serde_yaml::Value as Yaml;
use std::fmt;

impl ModelSpec {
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
        if arch == Arch::Transformer {
            banded_training_defaults(&mut rest);
        }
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

/// The banded Transformer trains at the TCN's batch and crop and has one decoder layer unless
/// the entry says otherwise: the defaults are filled into the mapping before it is read, so the
/// checks and the canonical form see them as if written. One decoder layer because a second
/// made the training step 1.4 to 2.6 times as long (the models crate's `banded_profile` and
/// `transformer_cost` examples, loaded 2-core machine) and did not raise the AUROC at k on
/// HuGaDB's p01 fold (`experiments/hugadb-transformer-check.yaml`: 0.951 against 0.955 with
/// one layer at 8 × 64, 0.845 against 0.878 at 32 × 512).
fn banded_training_defaults(entry: &mut serde_yaml::Mapping) {
    let banded = matches!(entry.get("design"), Some(Yaml::String(d)) if d == TransformerDesign::Banded.name());
    if banded {
        let tcn = Training::tcn();
        for (key, value) in [
            ("batch", tcn.batch),
            ("crop", tcn.crop),
            ("decoder-layers", 1),
        ] {
            if !entry.contains_key(key) {
                entry.insert(Yaml::from(key), Yaml::from(value as u64));
            }
        }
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
    train_kernel: Option<String>,
});

raw_network!(RawTransformer {
    design: Option<String>,
    d_model: i64,
    heads: i64,
    encoder_layers: i64,
    decoder_layers: i64,
    feedforward: i64,
    dropout: f64,
    input_window: i64,
    train_kernel: Option<String>,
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
            None,
            &d.training,
        )
    }
}

impl Default for RawTransformer {
    fn default() -> Self {
        let d = TransformerSpec::default();
        RawTransformer::build(
            None,
            d.d_model as i64,
            d.heads as i64,
            d.encoder_layers as i64,
            d.decoder_layers as i64,
            d.feedforward as i64,
            d.dropout,
            d.input_window as i64,
            None,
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

/// `train-kernel: fused | burn` (absent: fused).
fn train_kernel(p: &mut Problems, r: &FieldPath, name: Option<&str>) -> TrainKernel {
    match name {
        None => TrainKernel::default(),
        Some(name) => TrainKernel::parse(name).unwrap_or_else(|| {
            p.push(
                r.key("train-kernel"),
                format!("train-kernel must be `fused` or `burn`, got `{name}`"),
            );
            TrainKernel::default()
        }),
    }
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
        let train_kernel = train_kernel(p, &r, self.train_kernel.as_deref());
        let training = self.check_training(p);
        TcnSpec {
            channels,
            kernel,
            dilations,
            dropout,
            weight_norm: self.weight_norm,
            train_kernel,
            training,
        }
    }
}

impl RawTransformer {
    fn check(self, p: &mut Problems) -> TransformerSpec {
        let r = FieldPath::root();
        let design = match self.design.as_deref() {
            None => TransformerDesign::default(),
            Some(name) => TransformerDesign::parse(name).unwrap_or_else(|| {
                p.push(
                    r.key("design"),
                    format!("design must be `per-window` or `banded`, got `{name}`"),
                );
                TransformerDesign::default()
            }),
        };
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
        let train_kernel = train_kernel(p, &r, self.train_kernel.as_deref());
        let training = self.check_training(p);
        TransformerSpec {
            design,
            train_kernel,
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
