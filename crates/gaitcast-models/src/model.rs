//! A trained model: the network, what it was trained on, and batch prediction.
//!
//! [`TrainedModel`] is what training returns, what an artifact folder holds and what the runner
//! evaluates: the [`Network`] (TCN or Transformer) on the inference device, plus the metadata a
//! consumer needs to feed it correctly ([`ModelMeta`]: feature names in input order, classes,
//! sample rate, normalisation, target window). [`TrainedModel::predict_sequence`] returns the
//! softmax probabilities of the whole target window at every step of a sequence,
//! `[t][offset][class]`, exactly what the streaming runtime produces one step at a time.

use burn::prelude::*;
use burn::tensor::activation::softmax;
use gaitcast_data::window::TargetWindow;
use gaitcast_data::{Class, Sequence};
use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};
use crate::init::ModelRng;
use crate::net::SequenceNet;
use crate::norm::{Normalization, select_columns};
use crate::tcn::{Tcn, TcnConfig};
use crate::train::TrainingSummary;
use crate::transformer::{TransformerConfig, TransformerNet};

/// Which network, with its hyper-parameters. Serialised with an `arch` tag:
/// `{"arch": "tcn", "n_features": 2, ...}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "arch", rename_all = "kebab-case")]
pub enum Architecture {
    Tcn(TcnConfig),
    Transformer(TransformerConfig),
}

impl Architecture {
    /// `tcn` or `transformer`.
    pub fn name(&self) -> &'static str {
        match self {
            Architecture::Tcn(_) => "tcn",
            Architecture::Transformer(_) => "transformer",
        }
    }

    pub fn check(&self) -> Result<()> {
        match self {
            Architecture::Tcn(c) => c.check(),
            Architecture::Transformer(c) => c.check(),
        }
    }

    pub fn n_features(&self) -> usize {
        match self {
            Architecture::Tcn(c) => c.n_features,
            Architecture::Transformer(c) => c.n_features,
        }
    }

    /// N.
    pub fn target_half(&self) -> usize {
        match self {
            Architecture::Tcn(c) => c.target_half,
            Architecture::Transformer(c) => c.target_half,
        }
    }

    pub fn n_classes(&self) -> usize {
        match self {
            Architecture::Tcn(c) => c.n_classes,
            Architecture::Transformer(c) => c.n_classes,
        }
    }

    /// M + 1: the TCN's receptive field, or the Transformer's window.
    pub fn input_window(&self) -> usize {
        match self {
            Architecture::Tcn(c) => c.receptive_field(),
            Architecture::Transformer(c) => c.input_window,
        }
    }

    /// Builds the network with parameters drawn from `rng`.
    pub fn init(&self, device: &Device, rng: &mut ModelRng) -> Result<Network> {
        Ok(match self {
            Architecture::Tcn(c) => Network::Tcn(c.init(device, rng)?),
            Architecture::Transformer(c) => Network::Transformer(c.init(device, rng)?),
        })
    }
}

/// A network of either architecture.
// A model holds one network; the variants' size difference costs nothing worth a box.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum Network {
    Tcn(Tcn),
    Transformer(TransformerNet),
}

impl Network {
    pub fn parameter_count(&self) -> usize {
        match self {
            Network::Tcn(n) => n.parameter_count(),
            Network::Transformer(n) => n.parameter_count(),
        }
    }

    /// Target-window probabilities `[t][2N+1][classes]` of normalised inputs `[feature][t]`.
    pub fn predict_normalized(&self, x: &[Vec<f32>], device: &Device) -> Result<Vec<f32>> {
        match self {
            Network::Tcn(n) => predict_probs(n, x, device),
            Network::Transformer(n) => predict_probs(n, x, device),
        }
    }
}

/// What a consumer of a model must know besides its weights.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelMeta {
    pub architecture: Architecture,
    /// Input features, in the order the network reads them.
    pub features: Vec<String>,
    /// Output classes, in the order of the logits.
    pub classes: Vec<Class>,
    pub rate_hz: f64,
    pub normalization: Normalization,
    /// How it was trained, when it was trained by this crate.
    pub training: Option<TrainingSummary>,
}

impl ModelMeta {
    /// Checks that the pieces fit together (feature count, classes, normalisation).
    pub fn check(&self) -> Result<()> {
        self.architecture.check()?;
        self.normalization.check()?;
        let n = self.architecture.n_features();
        if self.features.len() != n || self.normalization.len() != n {
            return Err(ModelError::Config(format!(
                "the {} reads {n} features but {} feature names and {} normalisation entries \
                 are given",
                self.architecture.name(),
                self.features.len(),
                self.normalization.len()
            )));
        }
        if self.classes.len() != self.architecture.n_classes() {
            return Err(ModelError::Config(format!(
                "the {} has {} outputs per offset but {} classes are named",
                self.architecture.name(),
                self.architecture.n_classes(),
                self.classes.len()
            )));
        }
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0) {
            return Err(ModelError::Config(format!(
                "sample rate must be positive, got {}",
                self.rate_hz
            )));
        }
        Ok(())
    }

    pub fn target_window(&self) -> TargetWindow {
        TargetWindow::new(self.architecture.target_half())
    }
}

/// A network with its metadata, ready for inference.
#[derive(Debug, Clone)]
pub struct TrainedModel {
    pub meta: ModelMeta,
    pub network: Network,
    pub(crate) device: Device,
}

impl TrainedModel {
    /// Assembles a model from parts, checking that they fit. The network must live on `device`
    /// without autodiff (see [`burn::module::Module::valid`]).
    pub fn new(meta: ModelMeta, network: Network, device: Device) -> Result<Self> {
        meta.check()?;
        if network.parameter_count() == 0 {
            return Err(ModelError::Config("the network has no parameters".into()));
        }
        Ok(Self {
            meta,
            network,
            device,
        })
    }

    /// Softmax probabilities of the target window at every step of `seq`, row-major
    /// `[t][2N+1][classes]`; the model's features are looked up in `seq` by name.
    pub fn predict_sequence(&self, seq: &Sequence) -> Result<Vec<f32>> {
        let cols = select_columns(seq, &self.meta.features)?;
        self.predict_columns(&cols)
    }

    /// [`predict_sequence`](Self::predict_sequence) on raw columns in the model's feature order.
    pub fn predict_columns(&self, columns: &[&[f32]]) -> Result<Vec<f32>> {
        let n = self.meta.features.len();
        if columns.len() != n {
            return Err(ModelError::Input(format!(
                "the model reads {n} features, {} columns given",
                columns.len()
            )));
        }
        let len = columns.first().map_or(0, |c| c.len());
        if columns.iter().any(|c| c.len() != len) {
            return Err(ModelError::Input("columns differ in length".into()));
        }
        let norm = &self.meta.normalization;
        let x: Vec<Vec<f32>> = columns
            .iter()
            .enumerate()
            .map(|(f, col)| col.iter().map(|&v| norm.apply(f, v)).collect())
            .collect();
        self.network.predict_normalized(&x, &self.device)
    }

    pub fn target_window(&self) -> TargetWindow {
        self.meta.target_window()
    }

    pub fn parameter_count(&self) -> usize {
        self.network.parameter_count()
    }

    /// The device the network runs on.
    pub fn device(&self) -> &Device {
        &self.device
    }
}

/// Runs `net` over normalised inputs `[feature][t]` in chunks of its preferred length, each
/// chunk fed with M samples of history, so the result equals one full-sequence pass.
pub(crate) fn predict_probs<N: SequenceNet>(
    net: &N,
    x: &[Vec<f32>],
    device: &Device,
) -> Result<Vec<f32>> {
    let features = x.len();
    let len = x.first().map_or(0, Vec::len);
    let w = 2 * net.target_half() + 1;
    let c = net.n_classes();
    let history = net.input_window() - 1;
    let chunk = net.chunk_len().max(1);
    let mut out = vec![0f32; len * w * c];
    let mut t0 = 0;
    while t0 < len {
        let t1 = (t0 + chunk).min(len);
        let start = t0.saturating_sub(history);
        let span = t1 - start;
        let mut data = Vec::with_capacity(features * span);
        for col in x {
            data.extend_from_slice(&col[start..t1]);
        }
        let input = Tensor::<3>::from_data(TensorData::new(data, [1, features, span]), device);
        let logits = net.forward_tail(input, t0 - start, None);
        // [1, t1 − t0, 2N+1, classes] is already the output's row layout.
        let probs = softmax(logits, 3)
            .into_data()
            .try_to_vec::<f32>()
            .map_err(|e| ModelError::Input(format!("reading predictions: {e:?}")))?;
        out[t0 * w * c..t1 * w * c].copy_from_slice(&probs);
        t0 = t1;
    }
    Ok(out)
}
