//! [`Predictor`]: one interface over every fitted model (TCN, Transformer, Random Forest).
//!
//! A predictor maps a sequence to the probabilities of its target window at every step,
//! `[t][2N+1][classes]` (N = 0 for the forest), saves itself to a model folder with what a
//! consumer needs to feed it (config, normalisation or window statistics, a model card) and
//! loads back from one, choosing the architecture from the folder's `config.json`.
//!
//! It is an enum rather than a trait object: the set of architectures is closed and known to
//! this crate, loading must return a value whose architecture is only known once the folder is
//! read, and the callers that need more than the common interface (fine-tuning continues from a
//! network's weights; the suit streams a TCN) match on it instead of downcasting.

use std::path::Path;

use gaitcast_data::window::TargetWindow;
use gaitcast_data::{Class, Sequence};

use crate::artifact::CONFIG_FILE;
use crate::error::{ModelError, Result};
use crate::forest::model::FOREST_ARCH;
use crate::forest::{FOREST_FILE, ForestModel};
use crate::model::TrainedModel;
use crate::train::{ComputeDevice, TrainingSummary};

/// A fitted model of any architecture, ready to predict. One exists per run at a time, so
/// the variants' sizes do not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum Predictor {
    /// A TCN or a Transformer.
    Net(TrainedModel),
    /// The Random Forest over window statistics.
    Forest(ForestModel),
}

impl From<TrainedModel> for Predictor {
    fn from(m: TrainedModel) -> Self {
        Predictor::Net(m)
    }
}

impl From<ForestModel> for Predictor {
    fn from(m: ForestModel) -> Self {
        Predictor::Forest(m)
    }
}

impl Predictor {
    /// `tcn`, `transformer` or `random-forest` (the spec's `arch`).
    pub fn arch(&self) -> &'static str {
        match self {
            Predictor::Net(m) => m.meta.architecture.name(),
            Predictor::Forest(_) => FOREST_ARCH,
        }
    }

    /// Input signals, in the order the model reads them.
    pub fn features(&self) -> &[String] {
        match self {
            Predictor::Net(m) => &m.meta.features,
            Predictor::Forest(f) => f.features(),
        }
    }

    /// Output classes, in the order of the probabilities.
    pub fn classes(&self) -> &[Class] {
        match self {
            Predictor::Net(m) => &m.meta.classes,
            Predictor::Forest(f) => f.classes(),
        }
    }

    pub fn rate_hz(&self) -> f64 {
        match self {
            Predictor::Net(m) => m.meta.rate_hz,
            Predictor::Forest(f) => f.rate_hz(),
        }
    }

    /// The offsets it estimates (N = 0 for the forest).
    pub fn target_window(&self) -> TargetWindow {
        match self {
            Predictor::Net(m) => m.target_window(),
            Predictor::Forest(f) => f.target_window(),
        }
    }

    /// M + 1: the samples an estimate depends on (the forest's window).
    pub fn input_window(&self) -> usize {
        match self {
            Predictor::Net(m) => m.meta.architecture.input_window(),
            Predictor::Forest(f) => f.window(),
        }
    }

    /// Probabilities of the target window at every step of `seq`, row-major
    /// `[t][2N+1][classes]`; the model's features are looked up in `seq` by name. A forest's
    /// steps before its first full window are uniform.
    pub fn predict_sequence(&self, seq: &Sequence) -> Result<Vec<f32>> {
        match self {
            Predictor::Net(m) => m.predict_sequence(seq),
            Predictor::Forest(f) => f.predict_sequence(seq),
        }
    }

    /// How a network was trained (epochs, validation, fit check); `None` for a forest, which
    /// has no training curve.
    pub fn training(&self) -> Option<&TrainingSummary> {
        match self {
            Predictor::Net(m) => m.meta.training.as_ref(),
            Predictor::Forest(_) => None,
        }
    }

    /// The network, when it is one.
    pub fn network(&self) -> Option<&TrainedModel> {
        match self {
            Predictor::Net(m) => Some(m),
            Predictor::Forest(_) => None,
        }
    }

    /// The model card (Markdown) its folder holds.
    pub fn model_card(&self) -> String {
        match self {
            Predictor::Net(m) => m.model_card(),
            Predictor::Forest(f) => f.model_card(),
        }
    }

    /// Writes its model folder `dir` (created if needed); `config.json` last.
    pub fn save(&self, dir: impl AsRef<Path>) -> Result<()> {
        match self {
            Predictor::Net(m) => m.save(dir),
            Predictor::Forest(f) => f.save(dir),
        }
    }

    /// Loads a model folder of any architecture (networks onto burn-flex).
    pub fn load(dir: impl AsRef<Path>) -> Result<Self> {
        Self::load_on(dir, ComputeDevice::Flex)
    }

    /// Loads a model folder of any architecture; a network goes onto `device`. The
    /// architecture is `config.json`'s `architecture.arch`; a folder with only a `forest.json`
    /// (an older forest) is refused with an error naming the missing `config.json`.
    pub fn load_on(dir: impl AsRef<Path>, device: ComputeDevice) -> Result<Self> {
        let dir = dir.as_ref();
        let config = dir.join(CONFIG_FILE);
        let is_forest = match std::fs::read_to_string(&config) {
            Ok(text) => {
                let value: serde_json::Value =
                    serde_json::from_str(&text).map_err(|e| ModelError::json(&config, e))?;
                value["architecture"]["arch"] == FOREST_ARCH
            }
            Err(_) => dir.join(FOREST_FILE).is_file(),
        };
        if is_forest {
            Ok(Predictor::Forest(ForestModel::load(dir)?))
        } else {
            Ok(Predictor::Net(TrainedModel::load_on(dir, device)?))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::forest::ForestParams;
    use crate::model::Architecture;
    use crate::tcn::TcnConfig;
    use crate::testutil::{features, toy_sequence, untrained};
    use crate::transformer::TransformerConfig;

    fn bits(v: &[f32]) -> Vec<u32> {
        v.iter().map(|p| p.to_bits()).collect()
    }

    fn round_trip(model: Predictor, seq: &Sequence) -> Predictor {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("model");
        model.save(&path).expect("saves");
        let loaded = Predictor::load(&path).expect("loads");
        assert_eq!(loaded.arch(), model.arch());
        assert_eq!(loaded.features(), model.features());
        assert_eq!(loaded.classes(), model.classes());
        assert_eq!(loaded.rate_hz(), model.rate_hz());
        assert_eq!(loaded.target_window(), model.target_window());
        assert_eq!(loaded.input_window(), model.input_window());
        let before = model.predict_sequence(seq).expect("predicts");
        let after = loaded.predict_sequence(seq).expect("predicts");
        assert_eq!(
            before.len(),
            seq.len() * model.target_window().len() * model.classes().len()
        );
        assert_eq!(bits(&before), bits(&after), "{}", model.arch());
        assert_eq!(loaded.model_card(), model.model_card());
        loaded
    }

    #[test]
    fn every_architecture_round_trips_through_its_folder() {
        let seq = toy_sequence("s", "u9", 140, 11);
        let tcn = untrained(Architecture::Tcn(TcnConfig::new(2).with_target_half(4)), 5);
        let loaded = round_trip(Predictor::Net(tcn), &seq);
        assert_eq!(loaded.arch(), "tcn");
        assert_eq!(loaded.target_window().len(), 9);

        let transformer = untrained(
            Architecture::Transformer(
                TransformerConfig::new(2)
                    .with_d_model(8)
                    .with_n_heads(2)
                    .with_d_ff(16)
                    .with_encoder_layers(1)
                    .with_decoder_layers(1)
                    .with_target_half(3),
            ),
            6,
        );
        assert_eq!(
            round_trip(Predictor::Net(transformer), &seq).arch(),
            "transformer"
        );

        let train: Vec<Sequence> = (0..2)
            .map(|i| toy_sequence(&format!("t{i}"), &format!("u{i}"), 160, i))
            .collect();
        let refs: Vec<&Sequence> = train.iter().collect();
        let params = ForestParams::default()
            .n_trees(5)
            .seed(2)
            .check()
            .expect("valid");
        let forest =
            ForestModel::fit(&refs, &features(), 15, &[0, 2, 3, 5], &params).expect("fits");
        let loaded = round_trip(Predictor::Forest(forest), &seq);
        assert_eq!(loaded.arch(), "random-forest");
        assert_eq!(loaded.target_window().len(), 1);
        assert_eq!(loaded.input_window(), 15);
        assert!(loaded.training().is_none() && loaded.network().is_none());
    }

    #[test]
    fn an_empty_folder_names_the_missing_config() {
        let dir = tempfile::tempdir().expect("temp dir");
        let err = Predictor::load(dir.path()).expect_err("nothing to load");
        assert!(err.to_string().contains(CONFIG_FILE), "{err}");
    }
}
