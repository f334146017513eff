//! The encoder–decoder Transformer, a drop-in replacement for the TCN (paper Sec. IV-E), in two
//! designs with the same contract.
//!
//! Same input and output as the TCN: at step `t` it reads the input window `f[t−M ..= t]`
//! (M + 1 = 57 samples, zeros before the sequence start) and emits logits for every offset of
//! the target window `−N ..= N`. [`TransformerConfig::design`] picks how:
//!
//! - [`TransformerDesign::PerWindow`] ([`WindowTransformer`], the original and the default for
//!   configurations that do not name a design): every step encodes its own window of M + 1
//!   tokens (learned absolute positions, full attention inside the window) and decodes
//!   `decoder_queries` learned queries over it. Neighbouring steps share 56 of their 57 samples
//!   but nothing of their work: a crop of 512 scored steps encodes 512 × 57 tokens.
//! - [`TransformerDesign::Banded`] ([`BandedTransformer`]): one pass over the whole crop, like
//!   the TCN's convolutions. Each sample is one token; every encoder layer is causal banded
//!   self-attention (a token attends to itself and the `r` tokens before it, with a learned
//!   bias per head and lag instead of absolute positions), and the decoder's learned queries
//!   attend, per step, to the last `r_d` encoded tokens. The bands add up to M
//!   (`r_1 + … + r_L + r_d = M`, see [`TransformerConfig::bands`]), so step `t` depends on
//!   exactly `t−M ..= t`, as in the other designs; a crop of 512 scored steps encodes 568 tokens.
//!
//! Training the banded design with one decoder layer under `TrainKernel::Fused` (the default)
//! computes its whole step by hand (the `fused` module); every other Transformer trains
//! through burn.
//!
//! Both are wrapped in [`TransformerNet`], the network the rest of the crate holds. A model
//! folder written before the banded design existed has no `design` in its `config.json` and
//! loads as the per-window design with its weights unchanged.
//!
//! Dropout draws from the caller's seeded generator (see [`crate::init`]); burn's in-layer
//! dropout (which draws from the backend's process-wide generator) is set to zero so that
//! training stays reproducible.
//!
//! ```
//! use burn::prelude::*;
//! use gaitcast_models::transformer::{TransformerConfig, TransformerDesign};
//! use gaitcast_models::SequenceNet;
//!
//! let device = Device::flex();
//! let x = Tensor::<3>::zeros([2, 2, 10], &device); // [batch, features, time]
//! for design in [TransformerDesign::PerWindow, TransformerDesign::Banded] {
//!     let tf = TransformerConfig::new(2)
//!         .with_target_half(4)
//!         .with_design(Some(design))
//!         .init_seeded(&device, 0)?;
//!     // [batch, time, 2N+1, classes]
//!     assert_eq!(tf.forward_tail(x.clone(), 0, None).dims(), [2, 10, 9, 3]);
//! }
//! # Ok::<(), gaitcast_models::ModelError>(())
//! ```

use burn::module::Module;
use burn::nn::Linear;
use burn::prelude::*;
use burn::store::ModuleRecord;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};
use crate::init::ModelRng;
use crate::net::SequenceNet;

mod banded;
mod fused;
mod window;

pub use banded::{BandedAttention, BandedLayer, BandedTransformer, QueryLayer};
pub use window::WindowTransformer;

/// How the Transformer turns a stretch of input into per-step logits (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TransformerDesign {
    /// One encoded window of M + 1 tokens per step (the original design).
    #[default]
    PerWindow,
    /// Causal banded attention over the whole crop, one token per sample.
    Banded,
}

impl TransformerDesign {
    /// `per-window` or `banded` (the spec's and `config.json`'s spelling).
    pub fn name(self) -> &'static str {
        match self {
            TransformerDesign::PerWindow => "per-window",
            TransformerDesign::Banded => "banded",
        }
    }
}

/// Hyper-parameters of the Transformer, either design.
#[derive(Config, Debug, PartialEq)]
pub struct TransformerConfig {
    /// Number of input features.
    pub n_features: usize,
    /// M + 1, the input window (57, the TCN's receptive field).
    #[config(default = 57)]
    pub input_window: usize,
    #[config(default = 32)]
    pub d_model: usize,
    #[config(default = 4)]
    pub n_heads: usize,
    #[config(default = 2)]
    pub encoder_layers: usize,
    #[config(default = 2)]
    pub decoder_layers: usize,
    /// Width of the position-wise feed-forward block.
    #[config(default = 128)]
    pub d_ff: usize,
    #[config(default = 0.1)]
    pub dropout: f64,
    /// N, the half-width of the target window.
    #[config(default = 60)]
    pub target_half: usize,
    #[config(default = 3)]
    pub n_classes: usize,
    /// Learned decoder queries; each decodes `ceil((2N+1) / queries)` consecutive offsets.
    #[config(default = 11)]
    pub decoder_queries: usize,
    /// Steps per forward pass in batch prediction.
    #[config(default = 256)]
    pub predict_chunk: usize,
    /// The design; absent (`None`, and a `config.json` without the key) is
    /// [`TransformerDesign::PerWindow`], so model folders written before the key existed keep
    /// loading as what they are. An `Option` because burn's `Config` derive has no serde
    /// defaults and serde reads a missing `Option` as `None`.
    #[config(default = "None")]
    pub design: Option<TransformerDesign>,
}

impl TransformerConfig {
    /// The design, [`TransformerDesign::PerWindow`] when none is named.
    pub fn design(&self) -> TransformerDesign {
        self.design.unwrap_or_default()
    }

    /// Checks the hyper-parameters.
    pub fn check(&self) -> Result<()> {
        let bad = |m: String| Err(ModelError::Config(format!("transformer: {m}")));
        if self.n_features == 0 || self.input_window == 0 {
            return bad("needs at least one feature and a non-empty input window".into());
        }
        if self.d_model == 0 || self.n_heads == 0 || !self.d_model.is_multiple_of(self.n_heads) {
            return bad(format!(
                "d_model ({}) must be a positive multiple of the head count ({})",
                self.d_model, self.n_heads
            ));
        }
        if self.encoder_layers == 0 || self.decoder_layers == 0 || self.d_ff == 0 {
            return bad("needs at least one encoder layer, one decoder layer and d_ff > 0".into());
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return bad(format!("dropout must be in [0, 1), got {}", self.dropout));
        }
        if self.n_classes < 2 || self.predict_chunk == 0 || self.decoder_queries == 0 {
            return bad(
                "needs at least 2 classes, a decoder query and a positive prediction chunk".into(),
            );
        }
        Ok(())
    }

    /// Decoder queries actually used (at most one per offset) and offsets per query.
    pub fn query_layout(&self) -> (usize, usize) {
        let window = 2 * self.target_half + 1;
        let queries = self.decoder_queries.clamp(1, window);
        (queries, window.div_ceil(queries))
    }

    /// The banded design's lags: one band per encoder layer, then the decoder's. M is split as
    /// evenly as possible over the `encoder_layers + 1` attention stages (the encoder layers
    /// get the remainder), so the bands add up to M and step `t` reads exactly `t−M ..= t`:
    /// 19, 19 and 18 for M = 56 and two encoder layers.
    pub fn bands(&self) -> (Vec<usize>, usize) {
        let m = self.input_window.saturating_sub(1);
        let stages = self.encoder_layers + 1;
        let (base, extra) = (m / stages, m % stages);
        let encoder = (0..self.encoder_layers)
            .map(|l| base + usize::from(l < extra))
            .collect();
        (encoder, base)
    }

    /// Builds the network of the configured design with parameters drawn from `rng`, on
    /// `device`.
    pub fn init(&self, device: &Device, rng: &mut ModelRng) -> Result<TransformerNet> {
        self.check()?;
        Ok(match self.design() {
            TransformerDesign::PerWindow => {
                TransformerNet::PerWindow(window::init(self, device, rng))
            }
            TransformerDesign::Banded => TransformerNet::Banded(banded::init(self, device, rng)),
        })
    }

    /// [`init`](Self::init) with a generator seeded by `seed`.
    pub fn init_seeded(&self, device: &Device, seed: u64) -> Result<TransformerNet> {
        self.init(device, &mut ModelRng::seed_from_u64(seed))
    }
}

/// The model card's architecture line of a Transformer.
pub(crate) fn card_line(c: &TransformerConfig) -> String {
    let (queries, per_query) = c.query_layout();
    let common = format!(
        "d_model {}, {} heads, {} encoder + {} decoder layers, d_ff {}, dropout {}, \
         {queries} decoder queries of {per_query} offsets each",
        c.d_model, c.n_heads, c.encoder_layers, c.decoder_layers, c.d_ff, c.dropout
    );
    match c.design() {
        TransformerDesign::PerWindow => format!(
            "- Transformer (per-window design): {common}; each step encodes its own input \
             window of {} samples\n",
            c.input_window
        ),
        TransformerDesign::Banded => {
            let (bands, decoder_band) = c.bands();
            format!(
                "- Transformer (banded design): {common}; causal banded attention over the \
                 whole stretch, encoder bands {bands:?} and decoder band {decoder_band} \
                 (lags), together the input window of {} samples\n",
                c.input_window
            )
        }
    }
}

/// The class logits of every target offset from the decoded queries, the end of both designs:
/// the head maps each query to its run of `per_query` offsets, `[a, b, queries, d_model]` →
/// `[a, b, 2N+1, classes]` (the last run cut at the window's end).
fn offset_logits(
    head: &Linear,
    decoded: Tensor<4>,
    per_query: usize,
    window: usize,
    n_classes: usize,
) -> Tensor<4> {
    let [a, b, queries, _] = decoded.dims();
    let logits = head
        .forward(decoded)
        .reshape([a, b, queries * per_query, n_classes]);
    if queries * per_query == window {
        logits
    } else {
        logits.narrow(2, 0, window)
    }
}

/// `$body` with `$n` bound to the inner network, whichever design it is.
macro_rules! inner {
    ($net:expr, $n:ident => $body:expr) => {
        match $net {
            TransformerNet::PerWindow($n) => $body,
            TransformerNet::Banded($n) => $body,
        }
    };
}

/// A Transformer of either design.
///
/// Its weight record is the inner network's own (see [`TransformerNet::into_weights`]), so a
/// per-window model saved before this enum existed loads unchanged.
#[derive(Module, Debug)]
pub enum TransformerNet {
    PerWindow(WindowTransformer),
    Banded(BandedTransformer),
}

impl TransformerNet {
    pub fn design(&self) -> TransformerDesign {
        match self {
            TransformerNet::PerWindow(_) => TransformerDesign::PerWindow,
            TransformerNet::Banded(_) => TransformerDesign::Banded,
        }
    }

    /// Number of trainable scalars.
    pub fn parameter_count(&self) -> usize {
        self.num_params()
    }

    /// Logits of the target window at every step, the TCN's contract: input `[batch,
    /// features, time]`, normalised; output `[batch, time, 2N+1, classes]`.
    pub fn forward(&self, x: Tensor<3>) -> Tensor<4> {
        self.forward_tail(x, 0, None)
    }

    /// Logits of the target window for a batch of input windows, each encoded on its own:
    /// `[windows, M+1, features]` (oldest sample first, normalised) → `[windows, 2N+1,
    /// classes]`. For the banded design this is the per-window reference the crop pass must
    /// equal.
    pub fn forward_windows(&self, windows: Tensor<3>, rng: Option<&mut ModelRng>) -> Tensor<3> {
        inner!(self, n => n.forward_windows(windows, rng))
    }

    /// The weight record of the inner network, under its own parameter names (no variant
    /// prefix): what `weights.bpk` holds.
    pub fn into_weights(self) -> ModuleRecord {
        inner!(self, n => n.into_record())
    }

    /// Loads a record written by [`into_weights`](Self::into_weights) into a network of the
    /// same design and shapes (burn checks every parameter).
    pub fn load_weights(self, record: ModuleRecord) -> std::result::Result<Self, String> {
        Ok(match self {
            TransformerNet::PerWindow(n) => {
                TransformerNet::PerWindow(n.try_load_record(record).map_err(|e| e.to_string())?)
            }
            TransformerNet::Banded(n) => {
                TransformerNet::Banded(n.try_load_record(record).map_err(|e| e.to_string())?)
            }
        })
    }
}

impl SequenceNet for TransformerNet {
    fn forward_tail(&self, x: Tensor<3>, skip: usize, rng: Option<&mut ModelRng>) -> Tensor<4> {
        inner!(self, n => n.forward_tail(x, skip, rng))
    }

    fn input_window(&self) -> usize {
        inner!(self, n => n.input_window)
    }

    fn target_half(&self) -> usize {
        inner!(self, n => n.target_half)
    }

    fn n_classes(&self) -> usize {
        inner!(self, n => n.n_classes)
    }

    fn chunk_len(&self) -> usize {
        inner!(self, n => n.predict_chunk)
    }

    fn banded(&self) -> Option<&BandedTransformer> {
        match self {
            TransformerNet::Banded(n) => Some(n),
            TransformerNet::PerWindow(_) => None,
        }
    }
}

/// What the tests of both designs share.
#[cfg(test)]
pub(crate) mod testing {
    use burn::prelude::*;

    use super::{TransformerConfig, TransformerDesign};
    pub(crate) use crate::testutil::max_diff;

    pub fn device() -> Device {
        Device::flex()
    }

    /// The tests' small Transformer: input window 9 (M = 8), d_model 8, 2 heads, d_ff 16,
    /// N = 3, and 3 queries of 3 offsets (9 ≥ 7 offsets: exercises the cut to the window),
    /// with `layers` encoder and decoder layers.
    pub fn small(design: Option<TransformerDesign>, layers: usize) -> TransformerConfig {
        TransformerConfig::new(2)
            .with_input_window(9)
            .with_d_model(8)
            .with_n_heads(2)
            .with_encoder_layers(layers)
            .with_decoder_layers(layers)
            .with_d_ff(16)
            .with_target_half(3)
            .with_decoder_queries(3)
            .with_design(design)
    }

    pub fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
        t.into_data().try_to_vec::<f32>().expect("f32")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bands_add_up_to_the_input_window() {
        let cfg = TransformerConfig::new(2);
        assert_eq!(cfg.bands(), (vec![19, 19], 18));
        for (window, layers) in [(57, 1), (57, 3), (9, 2), (2, 2), (1, 1), (30, 4)] {
            let c = TransformerConfig::new(2)
                .with_input_window(window)
                .with_encoder_layers(layers);
            let (enc, dec) = c.bands();
            assert_eq!(enc.len(), layers);
            assert_eq!(
                enc.iter().sum::<usize>() + dec,
                window - 1,
                "{window} {layers}"
            );
            assert!(enc.iter().all(|&r| r == dec || r == dec + 1));
        }
    }

    /// Batch prediction in chunks (each with its M steps of history) equals one pass, for both
    /// designs.
    #[test]
    fn chunked_prediction_equals_one_pass() {
        use crate::model::Architecture;
        use crate::testutil::{toy_sequence, untrained};
        let seq = toy_sequence("s", "u1", 150, 4);
        for design in [TransformerDesign::PerWindow, TransformerDesign::Banded] {
            let cfg = testing::small(Some(design), 2);
            let one = untrained(
                Architecture::Transformer(cfg.clone().with_predict_chunk(1000)),
                9,
            );
            let chunked = untrained(Architecture::Transformer(cfg.with_predict_chunk(7)), 9);
            let a = one.predict_sequence(&seq).expect("predicts");
            let b = chunked.predict_sequence(&seq).expect("predicts");
            assert_eq!(a.len(), 150 * 7 * 3);
            let d = testing::max_diff(&a, &b);
            assert!(d < 1e-5, "{design:?}: chunks differ from one pass by {d}");
        }
    }

    #[test]
    fn a_config_without_a_design_is_the_per_window_one() {
        let with = TransformerConfig::new(2).with_design(Some(TransformerDesign::Banded));
        let json = serde_json::to_value(&with).expect("serialises");
        assert_eq!(json["design"], "banded");
        let back: TransformerConfig = serde_json::from_value(json.clone()).expect("reads back");
        assert_eq!(back, with);
        // A config.json written before the key existed.
        let mut old = json;
        old.as_object_mut().expect("object").remove("design");
        let old: TransformerConfig = serde_json::from_value(old).expect("reads");
        assert_eq!(old.design, None);
        assert_eq!(old.design(), TransformerDesign::PerWindow);
        let net = old.init_seeded(&Device::flex(), 0).expect("valid");
        assert_eq!(net.design(), TransformerDesign::PerWindow);
    }
}
