//! The per-window design: every step encodes its own input window (the original Transformer).
//!
//! The encoder sees the window as M + 1 tokens (a linear embedding of the features plus a
//! learned position embedding); the decoder has `decoder_queries` learned queries that attend
//! over the encoded window, each standing for a run of consecutive target offsets (11 queries
//! of 11 offsets for N = 60); a linear head turns each decoded query into the class logits of
//! its offsets. Layers are burn-nn's pre-norm Transformer layers.
//!
//! One query per offset (`decoder_queries` = 2N + 1) is the literal design, but it makes the
//! decoder, not the encoder, the cost of every step: 121 tokens of self-attention per window
//! against 57 in the encoder. Grouping offsets keeps the target window's resolution (the head
//! emits every offset) at an eleventh of the decoder's work.
//!
//! With `d_model` 32, 4 heads, 2 + 2 layers and a 128-wide feed-forward block it has about the
//! TCN's parameter count (62 753 against 66 363 for two features).
//!
//! Dropout is applied, from the caller's seeded generator, to the embedded input tokens, the
//! decoder queries and the decoded outputs.

use burn::module::Param;
use burn::nn::transformer::{
    TransformerDecoder, TransformerDecoderConfig, TransformerDecoderInput, TransformerEncoder,
    TransformerEncoderConfig, TransformerEncoderInput,
};
use burn::nn::{Initializer, Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::ops::PadMode;

use super::TransformerConfig;
use crate::init::{ModelRng, SeededInit, dropout, uniform_param};

/// Builds the per-window network of `cfg` (checked) with parameters drawn from `rng`.
pub(super) fn init(
    cfg: &TransformerConfig,
    device: &Device,
    rng: &mut ModelRng,
) -> WindowTransformer {
    let d = cfg.d_model;
    let (queries, per_query) = cfg.query_layout();
    // Built with constant initialisers (no backend randomness), then re-drawn from `rng`.
    let encoder = TransformerEncoderConfig::new(d, cfg.d_ff, cfg.n_heads, cfg.encoder_layers)
        .with_dropout(0.0)
        .with_norm_first(true)
        .with_initializer(Initializer::Zeros)
        .init(device);
    let decoder = TransformerDecoderConfig::new(d, cfg.d_ff, cfg.n_heads, cfg.decoder_layers)
        .with_dropout(0.0)
        .with_norm_first(true)
        .with_initializer(Initializer::Zeros)
        .init(device);
    let embed = LinearConfig::new(cfg.n_features, d)
        .with_initializer(Initializer::Zeros)
        .init(device);
    let head = LinearConfig::new(d, per_query * cfg.n_classes)
        .with_initializer(Initializer::Zeros)
        .init(device);
    let mut init = SeededInit::new(rng);
    let encoder = encoder.map(&mut init);
    let decoder = decoder.map(&mut init);
    let embed = embed.map(&mut init);
    let head = head.map(&mut init);
    // Learned embeddings start small, like BERT's (uniform ±0.02).
    let input_pos = uniform_param([cfg.input_window, d], 0.02, rng, device);
    let queries = uniform_param([queries, d], 0.02, rng, device);
    WindowTransformer {
        embed,
        input_pos,
        queries,
        encoder,
        decoder,
        head,
        input_window: cfg.input_window,
        target_half: cfg.target_half,
        n_classes: cfg.n_classes,
        dropout: cfg.dropout,
        predict_chunk: cfg.predict_chunk,
        offsets_per_query: per_query,
    }
}

/// Encoder over the input window, decoder over one query per target offset.
#[derive(Module, Debug)]
pub struct WindowTransformer {
    /// Features → `d_model`, per input sample.
    pub embed: Linear,
    /// Learned position embedding of the input window, `[M+1, d_model]`.
    pub input_pos: Param<Tensor<2>>,
    /// Learned decoder queries, `[queries, d_model]`.
    pub queries: Param<Tensor<2>>,
    pub encoder: TransformerEncoder,
    pub decoder: TransformerDecoder,
    /// `d_model` → class logits of the query's offsets.
    pub head: Linear,
    pub input_window: usize,
    pub target_half: usize,
    pub n_classes: usize,
    pub dropout: f64,
    pub predict_chunk: usize,
    pub offsets_per_query: usize,
}

impl WindowTransformer {
    /// Logits of the target window for a batch of input windows.
    ///
    /// - input: `[windows, M+1, features]`, oldest sample first, normalised;
    /// - output: `[windows, 2N+1, classes]`.
    pub fn forward_windows(&self, windows: Tensor<3>, mut rng: Option<&mut ModelRng>) -> Tensor<3> {
        let [n, m1, _] = windows.dims();
        let [queries, d] = self.queries.dims();
        let w = self.window_len();
        let tokens = self.embed.forward(windows) + self.input_pos.val().reshape([1, m1, d]);
        let tokens = dropout(tokens, self.dropout, rng.as_deref_mut());
        let memory = self.encoder.forward(TransformerEncoderInput::new(tokens));
        let queries_in = self
            .queries
            .val()
            .reshape([1, queries, d])
            .expand([n, queries, d]);
        let queries_in = dropout(queries_in, self.dropout, rng.as_deref_mut());
        let decoded = self
            .decoder
            .forward(TransformerDecoderInput::new(queries_in, memory));
        let decoded = dropout(decoded, self.dropout, rng);
        super::offset_logits(
            &self.head,
            decoded.unsqueeze::<4>(),
            self.offsets_per_query,
            w,
            self.n_classes,
        )
        .reshape([n, w, self.n_classes])
    }

    /// Logits of the target window at every step, the TCN's contract.
    ///
    /// - input: `[batch, features, time]`, normalised;
    /// - output: `[batch, time, 2N+1, classes]`; step `t` reads inputs `t−M ..= t`, zeros
    ///   before the first one.
    pub fn forward(&self, x: Tensor<3>) -> Tensor<4> {
        self.forward_tail(x, 0, None)
    }

    /// Number of trainable scalars.
    pub fn parameter_count(&self) -> usize {
        self.num_params()
    }

    /// 2N + 1.
    pub fn window_len(&self) -> usize {
        2 * self.target_half + 1
    }
}

impl WindowTransformer {
    /// Logits `[batch, time − skip, 2N+1, classes]` of the steps `skip..` of `[batch, features,
    /// time]` (the [`SequenceNet`](crate::net::SequenceNet) contract [`super::TransformerNet`]
    /// implements).
    pub fn forward_tail(&self, x: Tensor<3>, skip: usize, rng: Option<&mut ModelRng>) -> Tensor<4> {
        let [batch, features, time] = x.dims();
        let m = self.input_window - 1;
        let steps = time.saturating_sub(skip);
        // Zeros before the first input, then one window of M+1 samples per step.
        let padded = x.pad([(0, 0), (0, 0), (m, 0)], PadMode::Constant(0.0));
        let windows: Tensor<4> = padded.unfold(2, self.input_window, 1); // [B, F, T, M+1]
        let windows = windows
            .slice([0..batch, 0..features, skip..time, 0..self.input_window])
            .permute([0, 2, 3, 1]) // [B, T', M+1, F]
            .reshape([batch * steps, self.input_window, features]);
        let w = self.window_len();
        self.forward_windows(windows, rng)
            .reshape([batch, steps, w, self.n_classes])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::net::SequenceNet;
    use crate::transformer::testing::{device, max_diff, values};

    fn small() -> TransformerConfig {
        crate::transformer::testing::small(None, 1)
    }

    fn ramp(features: usize, time: usize) -> Vec<f32> {
        (0..features * time)
            .map(|i| ((i as f32) * 0.21).cos())
            .collect()
    }

    #[test]
    fn output_shape_matches_the_tcn_contract() {
        let tf = small().init_seeded(&device(), 0).expect("valid");
        let x = Tensor::<3>::from_data(TensorData::new(ramp(2, 20), [1, 2, 20]), &device());
        let out = tf.forward(x.clone());
        assert_eq!(out.dims(), [1, 20, 7, 3]);
        assert_eq!(tf.forward_tail(x, 5, None).dims(), [1, 15, 7, 3]);
        let windows = Tensor::<3>::zeros([4, 9, 2], &device());
        assert_eq!(tf.forward_windows(windows, None).dims(), [4, 7, 3]);
    }

    #[test]
    fn default_parameter_count_is_close_to_the_tcn() {
        let tf = TransformerConfig::new(2)
            .init_seeded(&device(), 0)
            .expect("valid");
        // Embedding 2·32+32; positions 57·32; 11 queries 11·32; per encoder layer attention
        // 4·(32·32+32) = 4224, feed-forward (32·128+128) + (128·32+32) = 8352, two norms 128;
        // per decoder layer two attentions, the feed-forward and three norms; the head maps 32
        // to 11 offsets × 3 classes.
        let encoder = 2 * (4224 + 8352 + 128);
        let decoder = 2 * (2 * 4224 + 8352 + 192);
        let head = 32 * 33 + 33;
        assert_eq!(
            tf.parameter_count(),
            96 + 57 * 32 + 11 * 32 + encoder + decoder + head
        );
        assert_eq!(tf.parameter_count(), 62_753);
        let tcn = crate::tcn::TcnConfig::new(2)
            .init_seeded(&device(), 0)
            .expect("valid");
        let ratio = tf.parameter_count() as f64 / tcn.parameter_count() as f64;
        assert!((0.9..1.1).contains(&ratio), "{ratio}");
        // One query per offset, the literal layout, is available too.
        let literal = TransformerConfig::new(2)
            .with_decoder_queries(121)
            .init_seeded(&device(), 0)
            .expect("valid");
        assert_eq!(
            literal.parameter_count(),
            62_753 - 11 * 32 + 121 * 32 - head + 99
        );
    }

    #[test]
    fn tail_equals_the_full_pass_and_steps_are_causal() {
        let tf = small().init_seeded(&device(), 4).expect("valid");
        let n = 24;
        let base = ramp(2, n);
        let x = Tensor::<3>::from_data(TensorData::new(base.clone(), [1, 2, n]), &device());
        let full = values(tf.forward(x.clone()));
        let tail = values(tf.forward_tail(x, 10, None));
        // [1, T, 7, 3]: steps 10.. of the full pass are the tail.
        assert_eq!(tail.len(), (n - 10) * 21);
        let d = max_diff(&full[10 * 21..], &tail);
        assert!(d < 1e-5, "tail differs from the full pass by {d}");
        // Changing input at t = 15 leaves steps < 15 alone.
        let mut changed = base;
        changed[15] += 2.0;
        let y = Tensor::<3>::from_data(TensorData::new(changed, [1, 2, n]), &device());
        let other = values(tf.forward(y));
        assert_eq!(full[..15 * 21], other[..15 * 21]);
        assert_ne!(full[15 * 21..16 * 21], other[15 * 21..16 * 21]);
    }
}
