//! Model artifacts: a folder with the weights, a `config.json` and a model card.
//!
//! ```text
//! model/
//!   config.json     architecture, classes, features, rate, normalisation, N, M+1, training
//!   weights.bpk     burn's burnpack record of the network's parameters
//!   MODEL_CARD.md   what the model is, what it reads and emits, how it was trained
//! ```
//!
//! `config.json` is everything needed to rebuild the network and feed it: loading builds the
//! architecture it names and applies the weight record, which burn validates (every parameter
//! present, shapes equal). The round trip is exact: floats are written in shortest round-trip
//! form and the weights as raw bytes. The config is written last, so a folder with a
//! `config.json` is complete.

use std::fs;
use std::path::Path;

use burn::module::Module;
use burn::store::ModuleRecord;
use gaitcast_data::Class;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};
use crate::init::ModelRng;
use crate::model::{Architecture, ModelMeta, Network, TrainedModel};
use crate::norm::Normalization;
use crate::train::{ComputeDevice, TrainingSummary};

pub const CONFIG_FILE: &str = "config.json";
pub const WEIGHTS_FILE: &str = "weights.bpk";
pub const CARD_FILE: &str = "MODEL_CARD.md";
/// The `format` value of a gaitcast model's `config.json`.
pub const FORMAT: &str = "gaitcast-model";
/// The layout version this build writes and reads.
pub const FORMAT_VERSION: u32 = 1;

/// The wire form of `config.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArtifactConfig {
    pub format: String,
    pub format_version: u32,
    pub architecture: Architecture,
    /// Class names in output order.
    pub classes: Vec<String>,
    /// Feature names in input order.
    pub features: Vec<String>,
    pub rate_hz: f64,
    /// N: the target window spans offsets −N..=N.
    pub target_half: usize,
    /// M + 1: the samples an output depends on.
    pub input_window: usize,
    pub normalization: Normalization,
    pub parameter_count: usize,
    /// The weight file, relative to the folder.
    pub weights: String,
    pub training: Option<TrainingSummary>,
}

impl ArtifactConfig {
    fn from_model(model: &TrainedModel) -> Self {
        let m = &model.meta;
        Self {
            format: FORMAT.to_string(),
            format_version: FORMAT_VERSION,
            architecture: m.architecture.clone(),
            classes: m.classes.iter().map(|c| c.name().to_string()).collect(),
            features: m.features.clone(),
            rate_hz: m.rate_hz,
            target_half: m.architecture.target_half(),
            input_window: m.architecture.input_window(),
            normalization: m.normalization.clone(),
            parameter_count: model.parameter_count(),
            weights: WEIGHTS_FILE.to_string(),
            training: m.training.clone(),
        }
    }

    /// Checks the fields against each other and returns the metadata they describe.
    fn into_meta(self, path: &Path) -> Result<ModelMeta> {
        let bad = |message: String| ModelError::Artifact {
            path: path.to_path_buf(),
            message,
        };
        if self.format != FORMAT || self.format_version != FORMAT_VERSION {
            return Err(bad(format!(
                "format {} v{} is not {FORMAT} v{FORMAT_VERSION}",
                self.format, self.format_version
            )));
        }
        if self.target_half != self.architecture.target_half()
            || self.input_window != self.architecture.input_window()
        {
            return Err(bad(format!(
                "target_half {} / input_window {} disagree with the architecture ({} / {})",
                self.target_half,
                self.input_window,
                self.architecture.target_half(),
                self.architecture.input_window()
            )));
        }
        let classes = self
            .classes
            .iter()
            .map(|c| Class::parse(c).ok_or_else(|| bad(format!("unknown class {c:?}"))))
            .collect::<Result<Vec<_>>>()?;
        let meta = ModelMeta {
            architecture: self.architecture,
            features: self.features,
            classes,
            rate_hz: self.rate_hz,
            normalization: self.normalization,
            training: self.training,
        };
        meta.check().map_err(|e| bad(e.to_string()))?;
        Ok(meta)
    }
}

impl TrainedModel {
    /// Writes the artifact folder `dir` (created if needed): weights, model card, then
    /// `config.json`.
    pub fn save(&self, dir: impl AsRef<Path>) -> Result<()> {
        let dir = dir.as_ref();
        fs::create_dir_all(dir).map_err(|e| ModelError::io(dir, e))?;
        let weights = dir.join(WEIGHTS_FILE);
        let record = match &self.network {
            Network::Tcn(n) => n.clone().into_record(),
            // The inner network's record, without the design as a name prefix.
            Network::Transformer(n) => n.clone().into_weights(),
        };
        record.save(&weights).map_err(|e| ModelError::Record {
            path: weights.clone(),
            message: e.to_string(),
        })?;
        let card = dir.join(CARD_FILE);
        write_atomic(&card, self.model_card().as_bytes())?;
        let config = dir.join(CONFIG_FILE);
        let json = serde_json::to_string_pretty(&ArtifactConfig::from_model(self))
            .map_err(|e| ModelError::json(&config, e))?;
        write_atomic(&config, json.as_bytes())
    }

    /// Loads the artifact folder `dir` onto burn-flex.
    pub fn load(dir: impl AsRef<Path>) -> Result<Self> {
        Self::load_on(dir, ComputeDevice::Flex)
    }

    /// Loads the artifact folder `dir` onto `device`.
    pub fn load_on(dir: impl AsRef<Path>, device: ComputeDevice) -> Result<Self> {
        let dir = dir.as_ref();
        let config_path = dir.join(CONFIG_FILE);
        let text = fs::read_to_string(&config_path).map_err(|e| ModelError::io(&config_path, e))?;
        let config: ArtifactConfig =
            serde_json::from_str(&text).map_err(|e| ModelError::json(&config_path, e))?;
        let weights = dir.join(&config.weights);
        let expected_params = config.parameter_count;
        let meta = config.into_meta(&config_path)?;
        let device = device.try_device()?;
        // The initial values are overwritten by the record; any seed will do.
        let fresh = meta
            .architecture
            .init(&device, &mut ModelRng::seed_from_u64(0))?;
        let record_err = |message: String| ModelError::Record {
            path: weights.clone(),
            message,
        };
        let record = ModuleRecord::load(&weights).map_err(|e| record_err(e.to_string()))?;
        let network = match fresh {
            Network::Tcn(n) => Network::Tcn(
                n.try_load_record(record)
                    .map_err(|e| record_err(e.to_string()))?,
            ),
            Network::Transformer(n) => {
                Network::Transformer(n.load_weights(record).map_err(record_err)?)
            }
        };
        if network.parameter_count() != expected_params {
            return Err(ModelError::Artifact {
                path: config_path,
                message: format!(
                    "config.json says {expected_params} parameters, the network has {}",
                    network.parameter_count()
                ),
            });
        }
        TrainedModel::new(meta, network, device)
    }

    /// The model card (Markdown) written into the artifact folder.
    pub fn model_card(&self) -> String {
        let m = &self.meta;
        let mut s = String::new();
        s.push_str(&format!("# gaitcast model: {}\n\n", m.architecture.name()));
        s.push_str(
            "Walking-mode perception for a hip exosuit (Abbate et al., *User-Tailored Learning \
             to Forecast Walking Modes for Exosuits*). At every step `k` the model reads the \
             last M+1 samples and estimates the walking mode at every offset of the target \
             window `k−N ..= k+N`.\n\n",
        );
        card_interface(&mut s, m);
        s.push_str("\n## Architecture\n\n");
        s.push_str(&format!("- parameters: {}\n", self.parameter_count()));
        card_architecture(&mut s, &m.architecture);
        s.push_str("\n## Training\n\n");
        match &m.training {
            None => s.push_str("Not recorded.\n"),
            Some(t) => card_training(&mut s, t),
        }
        s.push_str(
            "\n## Limits\n\n\
             Trained on few users; performance on a new user is what the cross-validation of \
             its run says, not more. Steps within M samples of a sequence start see zero \
             padding. Probabilities are not calibrated.\n",
        );
        s
    }
}

/// The model card's interface: inputs, windows, output and the normalisation.
fn card_interface(s: &mut String, m: &ModelMeta) {
    let n = m.architecture.target_half();
    let classes: Vec<&str> = m.classes.iter().map(|c| c.name()).collect();
    s.push_str("## Interface\n\n");
    s.push_str(&format!(
        "- inputs: {} at {} Hz, in this order: {}\n",
        m.features.len(),
        m.rate_hz,
        m.features
            .iter()
            .map(|f| format!("`{f}`"))
            .collect::<Vec<_>>()
            .join(", ")
    ));
    s.push_str(&format!(
        "- input window M+1 = {} samples ({:.2} s)\n",
        m.architecture.input_window(),
        m.architecture.input_window() as f64 / m.rate_hz
    ));
    s.push_str(&format!(
        "- output: softmax probabilities `[2N+1 = {}][{}]`, offsets −{n}..=+{n} \
         (±{:.2} s), classes {}\n",
        2 * n + 1,
        classes.len(),
        n as f64 / m.rate_hz,
        classes.join(", ")
    ));
    s.push_str("- normalisation (fitted on the training users, applied by every consumer):\n\n");
    s.push_str("| feature | mean | std |\n|---|---|---|\n");
    for (i, f) in m.features.iter().enumerate() {
        s.push_str(&format!(
            "| `{f}` | {} | {} |\n",
            m.normalization.mean[i], m.normalization.std[i]
        ));
    }
}

/// The model card's architecture line.
fn card_architecture(s: &mut String, architecture: &Architecture) {
    match architecture {
        Architecture::Tcn(c) => s.push_str(&format!(
            "- TCN: {} residual blocks, channels {:?}, kernel {}, dilations {:?}, dropout {}, \
             weight norm {}; receptive field {}\n",
            c.channels.len(),
            c.channels,
            c.kernel_size,
            c.dilations,
            c.dropout,
            c.weight_norm,
            c.receptive_field()
        )),
        Architecture::Transformer(c) => s.push_str(&crate::transformer::card_line(c)),
    }
}

/// The model card's training section of a recorded training.
fn card_training(s: &mut String, t: &TrainingSummary) {
    s.push_str(&format!(
        "- {} training sequences (users {}), {} validation sequences (users {})\n",
        t.train_sequences,
        t.train_users.join(", "),
        t.val_sequences,
        if t.val_users.is_empty() {
            "none".to_string()
        } else {
            t.val_users.join(", ")
        }
    ));
    if !t.config.validation_rule.is_empty() {
        s.push_str(&format!(
            "- validation: {}; loss {}\n",
            t.config.validation_rule,
            if t.config.val_loss_per_user {
                "averaged per validation user"
            } else {
                "pooled over all validation targets"
            }
        ));
    }
    s.push_str(&format!(
        "- AdamW lr {}, weight decay {}, batch {} × crops of {} steps, seed {}\n",
        t.config.lr, t.config.weight_decay, t.config.batch_size, t.config.crop_len, t.config.seed
    ));
    s.push_str(&format!(
        "- augmentation: angle offset ±{}, gain ±{}\n",
        t.config.augment.angle_offset_deg, t.config.augment.gain
    ));
    s.push_str(&format!(
        "- {} epochs run (max {}, at least {}, patience {}), best epoch {}\n",
        t.epochs_run,
        t.config.max_epochs,
        t.config.min_epochs,
        t.config.patience,
        t.best_epoch.map_or("-".to_string(), |e| e.to_string())
    ));
    if let Some(l) = t.best_val_loss {
        s.push_str(&format!("- best validation loss {l:.4}\n"));
    }
    if let Some(a) = t.best_val_auroc0 {
        s.push_str(&format!("- validation AUROC at offset 0: {a:.3}\n"));
    }
    if let Some(c) = &t.fit_check {
        s.push_str(&format!(
            "- fit check: {} (kept epoch's training loss {}, constant predictor's \
         {:.4})\n",
            if c.learned {
                "learned".to_string()
            } else {
                format!("**NOT LEARNED**: {}", c.reasons.join("; "))
            },
            c.train_loss.map_or("-".to_string(), |l| format!("{l:.4}")),
            c.chance_loss
        ));
    }
    if let Some(f) = &t.fine_tuned_from {
        s.push_str(&format!(
            "- fine-tuned (AdamW state fresh, normalisation kept) from a model trained \
         on {}{}\n",
            f.training
                .as_ref()
                .map_or("unrecorded data".to_string(), |p| format!(
                    "{} sequences (users {})",
                    p.train_sequences,
                    p.train_users.join(", ")
                )),
            f.val_loss
                .map(|l| format!("; its validation loss here {l:.4}"))
                .unwrap_or_default()
        ));
    }
}

/// Writes `bytes` to `path` atomically and durably (the layout crate's one atomic write: a
/// temporary sibling, fsynced, renamed, the folder fsynced).
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    gaitcast_layout::fs::write_atomic(path, bytes).map_err(|e| ModelError::Io {
        path: e.path,
        source: e.source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tcn::TcnConfig;
    use crate::testutil::{toy_sequence, untrained};
    use crate::transformer::TransformerConfig;

    fn params(model: &TrainedModel) -> Vec<Vec<f32>> {
        struct Collect(Vec<Vec<f32>>);
        impl burn::module::ModuleVisitor for Collect {
            fn visit_float<const D: usize>(
                &mut self,
                param: &burn::module::Param<burn::prelude::Tensor<D>>,
            ) {
                self.0.push(
                    param
                        .val()
                        .into_data()
                        .try_to_vec::<f32>()
                        .expect("f32 parameter"),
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
    fn save_load_round_trip_is_exact() {
        let archs = [
            Architecture::Tcn(TcnConfig::new(2).with_weight_norm(true)),
            Architecture::Transformer(
                TransformerConfig::new(2)
                    .with_d_model(8)
                    .with_n_heads(2)
                    .with_d_ff(16)
                    .with_encoder_layers(1)
                    .with_decoder_layers(1)
                    .with_target_half(5),
            ),
        ];
        let seq = toy_sequence("s", "u1", 120, 3);
        for arch in archs {
            let model = untrained(arch, 7);
            let dir = tempfile::tempdir().expect("temp dir");
            let path = dir.path().join("model");
            model.save(&path).expect("saves");
            for file in [CONFIG_FILE, WEIGHTS_FILE, CARD_FILE] {
                assert!(path.join(file).is_file(), "{file} missing");
            }
            let loaded = TrainedModel::load(&path).expect("loads");
            assert_eq!(loaded.meta, model.meta);
            assert_eq!(params(&loaded), params(&model));
            assert_eq!(
                loaded.predict_sequence(&seq).expect("predicts"),
                model.predict_sequence(&seq).expect("predicts")
            );
            // Saving the loaded model writes the same config.
            let again = dir.path().join("again");
            loaded.save(&again).expect("saves");
            let read = |p: &Path| fs::read_to_string(p.join(CONFIG_FILE)).expect("config");
            assert_eq!(read(&path), read(&again));
        }
    }

    /// `config.json` records the training device; a model trained on LibTorch must load in a
    /// build without the `tch` feature (the suit's), which only refuses to *run* on LibTorch.
    #[test]
    fn a_model_trained_on_libtorch_loads_in_every_build() {
        let mut model = untrained(Architecture::Tcn(TcnConfig::new(2).with_target_half(3)), 2);
        let config = crate::train::TrainConfig::new().with_device(ComputeDevice::LibTorchCpu);
        model.meta.training = Some(TrainingSummary {
            config: config.clone(),
            train_sequences: 1,
            val_sequences: 0,
            train_users: vec!["u1".into()],
            val_users: vec![],
            epochs_run: 1,
            best_epoch: Some(1),
            best_val_loss: None,
            best_val_auroc0: None,
            fine_tuned_from: None,
            fit_check: None,
        });
        let dir = tempfile::tempdir().expect("temp dir");
        model.save(dir.path()).expect("saves");
        let text = fs::read_to_string(dir.path().join(CONFIG_FILE)).expect("config");
        assert!(text.contains("\"lib-torch-cpu\""), "{text}");
        let loaded = TrainedModel::load(dir.path()).expect("loads on burn-flex in any build");
        assert_eq!(loaded.meta, model.meta);
        let on_torch = TrainedModel::load_on(dir.path(), ComputeDevice::LibTorchCpu);
        if cfg!(feature = "tch") {
            assert!(on_torch.is_ok(), "{:?}", on_torch.err());
            assert!(config.check().is_ok());
        } else {
            for err in [on_torch.err(), config.check().err()] {
                match err {
                    Some(ModelError::Config(m)) => assert!(m.contains("`tch` feature"), "{m}"),
                    other => panic!("expected a refusal naming the feature, got {other:?}"),
                }
            }
        }
    }

    #[test]
    fn config_json_is_checked_on_load() {
        let model = untrained(Architecture::Tcn(TcnConfig::new(2).with_target_half(3)), 1);
        let dir = tempfile::tempdir().expect("temp dir");
        model.save(dir.path()).expect("saves");
        let config = dir.path().join(CONFIG_FILE);
        let text = fs::read_to_string(&config).expect("config");
        let value: serde_json::Value = serde_json::from_str(&text).expect("json");
        assert_eq!(value["architecture"]["arch"], "tcn");
        assert_eq!(value["target_half"], 3);
        assert_eq!(value["input_window"], 57);
        assert_eq!(value["classes"], serde_json::json!(["SA", "LG", "SD"]));
        let card = fs::read_to_string(dir.path().join(CARD_FILE)).expect("card");
        assert!(card.contains("left_thigh_angle") && card.contains("receptive field 57"));

        let broken = |from: &str, to: &str| {
            fs::write(&config, text.replacen(from, to, 1)).expect("write");
            TrainedModel::load(dir.path()).expect_err("must be refused")
        };
        assert!(matches!(
            broken("\"SA\"", "\"UP\""),
            ModelError::Artifact { .. }
        ));
        assert!(matches!(
            broken("\"format_version\": 1", "\"format_version\": 9"),
            ModelError::Artifact { .. }
        ));
        assert!(matches!(
            broken("\"rate_hz\"", "\"surprise\": 1, \"rate_hz\""),
            ModelError::Json { .. }
        ));
        // Weights of another architecture do not load.
        let other = untrained(Architecture::Tcn(TcnConfig::new(2).with_target_half(4)), 1);
        let other_dir = tempfile::tempdir().expect("temp dir");
        other.save(other_dir.path()).expect("saves");
        fs::write(&config, &text).expect("write");
        fs::copy(
            other_dir.path().join(WEIGHTS_FILE),
            dir.path().join(WEIGHTS_FILE),
        )
        .expect("copy");
        assert!(matches!(
            TrainedModel::load(dir.path()),
            Err(ModelError::Record { .. })
        ));
    }
}
