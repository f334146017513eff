//! The banded design: one pass over the whole crop, every step's encoding shared with its
//! neighbours.
//!
//! Each input sample becomes one token (a linear embedding of its features; no absolute
//! position). An encoder layer is a pre-norm Transformer layer whose self-attention is causal
//! and banded: the token at `s` attends to the tokens `s − r ..= s` of the layer below, with a
//! learned additive bias per head and lag (initialised as ALiBi's per-head linear recency
//! slopes, so the layers see order from the first step). The decoder has `decoder_queries`
//! learned queries per step; each decoder layer lets them attend, with a bias per head, query
//! and lag, to the last `r_d + 1` encoded tokens up to the step, and a linear head turns each
//! decoded query into the class logits of its run of offsets (as in the per-window design).
//! The bands add up to M ([`TransformerConfig::bands`]), so step `t` reads exactly
//! `t − M ..= t`, and a step's output does not depend on where its crop starts: the crop pass
//! equals encoding each step's window on its own ([`BandedTransformer::forward_windows`]).
//!
//! Banded attention has two layouts, both dense burn tensor operations that autodiff knows,
//! both linear in the crop length ([`BandedAttention::forward`] picks one):
//!
//! - blocked ([`BandedAttention::forward_blocked`]), for the encoder's one query per step:
//!   blocks of `b ≥ r` consecutive query steps; block `i`'s queries attend to the `r + b` keys
//!   from `i·b − r` to `i·b + b − 1` through one batched matrix product, and a constant additive
//!   band (0 inside, −1e9 outside) plus the lag bias, gathered by a constant one-hot matrix,
//!   select the `r + 1` keys each query may see. About twice the needed scores, in few large
//!   products.
//! - shifted ([`BandedAttention::forward_shifted`]), for the decoder's several queries per
//!   step: the keys and values of every step's band stacked by lag (`r + 1` shifted views of
//!   the projected memory), so the scores are exactly `[batch, time, heads, queries, r + 1]`,
//!   with no mask. With 11 queries per step the scores are most of the step's memory traffic,
//!   and halving them beats the blocked layout; with one query its one tiny product per step
//!   and head loses (`examples/banded_profile.rs`).
//!
//! Where a training step goes (`banded_profile`, batch 32 × (56 + 512), 2 + 2 layers, 11
//! queries, forward and backward, loaded machine): the decoder layers about half of it, the
//! two encoder layers a sixth, the head and loss a twentieth. The spec therefore gives the
//! banded design one decoder layer unless told otherwise (`gaitcast-spec`'s model docs), and
//! under the fused training kernel such a network's whole training step is computed by hand
//! instead ([`super::fused`]).
//!
//! A stretch that does not start with M samples of history gets zeros in front (the TCN's
//! causal padding); layer by layer only the tokens the next stage still needs are kept.

use burn::module::Param;
use burn::nn::transformer::{PositionWiseFeedForward, PositionWiseFeedForwardConfig};
use burn::nn::{Initializer, LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::activation::softmax;
use burn::tensor::ops::PadMode;

use super::TransformerConfig;
use crate::init::{ModelRng, SeededInit, dropout, uniform_param};

/// What the band mask adds outside the band: far below any score, finite so that no
/// `−inf − (−inf)` can appear.
const OUTSIDE_BAND: f32 = -1.0e9;

/// Query steps per attention block at least (a band of 0 or 1 would make tiny blocks).
const MIN_BLOCK: usize = 8;

/// Builds the banded network of `cfg` (checked) with parameters drawn from `rng`.
pub(super) fn init(
    cfg: &TransformerConfig,
    device: &Device,
    rng: &mut ModelRng,
) -> BandedTransformer {
    let d = cfg.d_model;
    let (queries, per_query) = cfg.query_layout();
    let (bands, decoder_band) = cfg.bands();
    let linear = |d_in: usize, d_out: usize| {
        LinearConfig::new(d_in, d_out)
            .with_initializer(Initializer::Zeros)
            .init(device)
    };
    let norm = || LayerNormConfig::new(d).init(device);
    let attention = |band: usize, queries: usize| BandedAttention {
        query: linear(d, d),
        key: linear(d, d),
        value: linear(d, d),
        output: linear(d, d),
        lag_bias: Param::from_tensor(alibi(cfg.n_heads, queries, band, device)),
        heads: cfg.n_heads,
        band,
        block: band.max(MIN_BLOCK),
    };
    // Built with constant initialisers (no backend randomness), then re-drawn from `rng`.
    let mut seeded = SeededInit::new(rng);
    let embed = linear(cfg.n_features, d).map(&mut seeded);
    let encoder: Vec<BandedLayer> = bands
        .iter()
        .map(|&band| {
            let mut layer = BandedLayer {
                norm_attention: norm(),
                attention: attention(band, 1),
                norm_ff: norm(),
                ff: PositionWiseFeedForwardConfig::new(d, cfg.d_ff)
                    .with_dropout(0.0)
                    .with_initializer(Initializer::Zeros)
                    .init(device),
            }
            .map(&mut seeded);
            // The mapper re-draws every float parameter; the lag bias keeps its ALiBi start.
            layer.attention.lag_bias = Param::from_tensor(alibi(cfg.n_heads, 1, band, device));
            layer
        })
        .collect();
    let decoder: Vec<QueryLayer> = (0..cfg.decoder_layers)
        .map(|_| {
            let mut layer = QueryLayer {
                norm: norm(),
                attention: attention(decoder_band, queries),
            }
            .map(&mut seeded);
            layer.attention.lag_bias =
                Param::from_tensor(alibi(cfg.n_heads, queries, decoder_band, device));
            layer
        })
        .collect();
    let head = linear(d, per_query * cfg.n_classes).map(&mut seeded);
    BandedTransformer {
        embed,
        encoder,
        encoder_norm: norm(),
        // Learned embeddings start small, like BERT's (uniform ±0.02).
        queries: uniform_param([queries, d], 0.02, rng, device),
        decoder,
        head_norm: norm(),
        head,
        input_window: cfg.input_window,
        target_half: cfg.target_half,
        n_classes: cfg.n_classes,
        dropout: cfg.dropout,
        predict_chunk: cfg.predict_chunk,
        offsets_per_query: per_query,
    }
}

/// ALiBi's recency bias, `−m_h · lag` with slopes `m_h = 2^(−8(h+1)/H)`, the same for every
/// query: `[heads, queries, band + 1]`. Order-aware from the start, and learned afterwards.
fn alibi(heads: usize, queries: usize, band: usize, device: &Device) -> Tensor<3> {
    let mut values = Vec::with_capacity(heads * queries * (band + 1));
    for h in 0..heads {
        let slope = 2f32.powf(-8.0 * (h + 1) as f32 / heads as f32);
        for _ in 0..queries {
            values.extend((0..=band).map(|lag| -slope * lag as f32));
        }
    }
    Tensor::from_data(TensorData::new(values, [heads, queries, band + 1]), device)
}

/// Multi-head attention of `queries` tokens per step over the last `band + 1` tokens of a
/// sequence up to that step (see the module docs for the block layout).
#[derive(Module, Debug)]
pub struct BandedAttention {
    pub query: Linear,
    pub key: Linear,
    pub value: Linear,
    pub output: Linear,
    /// Additive score bias `[heads, queries, band + 1]` by lag (0 = the step itself).
    pub lag_bias: Param<Tensor<3>>,
    pub heads: usize,
    pub band: usize,
    /// Query steps per block (≥ `band`).
    pub block: usize,
}

impl BandedAttention {
    /// Attention of per-step queries over a sequence.
    ///
    /// - `queries`: `[batch or 1, time or 1, queries, d_model]` (broadcast over what is 1);
    /// - `memory`: `[batch, time, d_model]`;
    /// - output: `[batch, time, queries, d_model]`; step `t` attends to `memory[t − band ..= t]`
    ///   (positions before 0 hold zero keys and values: callers never read those steps).
    ///
    /// One query per step (the encoder) runs [`forward_blocked`](Self::forward_blocked): its
    /// products are few and large, where the shifted layout's are one tiny product per step
    /// and head (2.6× slower forward and backward at the TCN's batch, `banded_profile`).
    /// Several queries per step (the decoder) run [`forward_shifted`](Self::forward_shifted):
    /// it scores only the band, half the blocked layout's scores, and is about 10 % faster.
    pub fn forward(&self, queries: Tensor<4>, memory: Tensor<3>) -> Tensor<4> {
        if queries.dims()[2] == 1 {
            self.forward_blocked(queries, memory)
        } else {
            self.forward_shifted(queries, memory)
        }
    }

    /// [`forward`](Self::forward) with the keys and values of each step's band stacked by lag:
    /// `band + 1` shifted views of the projected memory give every step exactly the keys it
    /// may see, so the scores are `[batch, time, heads, queries, band + 1]` with no mask and
    /// no key outside the band.
    pub fn forward_shifted(&self, queries: Tensor<4>, memory: Tensor<3>) -> Tensor<4> {
        let [batch, time, d] = memory.dims();
        let [qb, qt, g, _] = queries.dims();
        let (h, r) = (self.heads, self.band);
        let dh = d / h;
        let lags = r + 1;
        // The score scale goes on the queries, the smallest tensor it can multiply; queries
        // broadcast over batch or time (the decoder's first layer) stay broadcast: the matrix
        // product expands them.
        let scale = 1.0 / (dh as f64).sqrt();
        let q = (self.query.forward(queries) * scale)
            .reshape([qb, qt, g, h, dh])
            .swap_dims(2, 3); // [B or 1, T or 1, H, G, dh]
        // [B, T, H, lags, dh]: lag l of step t is memory[t − l] (zeros before the start).
        let by_lag = |x: Tensor<3>| -> Tensor<5> {
            let x = x.pad([(0, 0), (r, 0), (0, 0)], PadMode::Constant(0.0));
            let views = (0..lags)
                .map(|lag| x.clone().narrow(1, r - lag, time))
                .collect::<Vec<_>>();
            Tensor::stack::<4>(views, 2)
                .reshape([batch, time, lags, h, dh])
                .swap_dims(2, 3)
        };
        let k = by_lag(self.key.forward(memory.clone()));
        let v = by_lag(self.value.forward(memory));
        let scores = q.matmul(k.swap_dims(3, 4)) + self.lag_bias.val().unsqueeze::<5>();
        let attended = softmax(scores, 4)
            .matmul(v) // [B, T, H, G, dh]
            .swap_dims(2, 3)
            .reshape([batch, time, g, d]);
        self.output.forward(attended)
    }

    /// [`forward`](Self::forward) in blocks of `block` query steps (the first layout): each
    /// block's queries attend to the `band + block` keys around it and a constant additive
    /// band masks the keys outside each query's band.
    pub fn forward_blocked(&self, queries: Tensor<4>, memory: Tensor<3>) -> Tensor<4> {
        let [batch, time, d] = memory.dims();
        let g = queries.dims()[2];
        let (h, r, bk) = (self.heads, self.band, self.block);
        let dh = d / h;
        let nb = time.div_ceil(bk);
        let tp = nb * bk;
        let q = self.query.forward(queries).expand([batch, time, g, d]);
        let q = q.pad(
            [(0, 0), (0, tp - time), (0, 0), (0, 0)],
            PadMode::Constant(0.0),
        );
        // [B, nb, H, bk·G, dh]
        let q = q
            .reshape([batch, nb, bk, g, h, dh])
            .permute([0, 1, 4, 2, 3, 5])
            .reshape([batch, nb, h, bk * g, dh]);
        // Keys and values with `r` zeros in front and the time padded to whole blocks, then cut
        // into overlapping blocks of r + bk: [B, nb, H, r + bk, dh].
        let blocks = |x: Tensor<3>| -> Tensor<5> {
            let x = x.pad([(0, 0), (r, tp - time), (0, 0)], PadMode::Constant(0.0));
            let main = x.clone().narrow(1, r, tp).reshape([batch, nb, bk, d]);
            let keys = if r == 0 {
                main
            } else {
                // The r positions before block i are the first r of the i-th bk-chunk of the
                // front-padded sequence.
                let before = x
                    .narrow(1, 0, tp)
                    .reshape([batch, nb, bk, d])
                    .narrow(2, 0, r);
                Tensor::cat(vec![before, main], 2)
            };
            keys.reshape([batch, nb, r + bk, h, dh])
                .permute([0, 1, 3, 2, 4])
        };
        let k = blocks(self.key.forward(memory.clone()));
        let v = blocks(self.value.forward(memory));
        let scale = 1.0 / (dh as f64).sqrt();
        let scores = q.matmul(k.swap_dims(3, 4)) * scale; // [B, nb, H, bk·G, r + bk]
        let scores = scores + self.block_bias(g).unsqueeze::<5>();
        let attended = softmax(scores, 4).matmul(v); // [B, nb, H, bk·G, dh]
        let attended = attended
            .reshape([batch, nb, h, bk, g, dh])
            .permute([0, 1, 3, 4, 2, 5])
            .reshape([batch, tp, g, d]);
        let attended = if tp == time {
            attended
        } else {
            attended.narrow(1, 0, time)
        };
        self.output.forward(attended)
    }

    /// The additive bias of one block, `[heads, bk · queries, r + bk]`: the lag bias where the
    /// key is in the query's band, [`OUTSIDE_BAND`] elsewhere. Query row `i·G + g` is step `i`
    /// of the block, query `g`; key column `j` is position `j − r` relative to the block start,
    /// so the lag is `i + r − j`.
    fn block_bias(&self, g: usize) -> Tensor<3> {
        let (h, r, bk) = (self.heads, self.band, self.block);
        let device = self.lag_bias.val().device();
        let keys = r + bk;
        let mut onehot = vec![0f32; (r + 1) * bk * keys];
        let mut mask = vec![OUTSIDE_BAND; bk * g * keys];
        for i in 0..bk {
            for j in i..=i + r {
                let lag = i + r - j;
                onehot[lag * bk * keys + i * keys + j] = 1.0;
                for q in 0..g {
                    mask[(i * g + q) * keys + j] = 0.0;
                }
            }
        }
        let onehot = Tensor::<2>::from_data(TensorData::new(onehot, [r + 1, bk * keys]), &device);
        let mask = Tensor::<3>::from_data(TensorData::new(mask, [1, bk * g, keys]), &device);
        let bias = self
            .lag_bias
            .val()
            .reshape([h * g, r + 1])
            .matmul(onehot) // [H·G, bk·keys]
            .reshape([h, g, bk, keys])
            .swap_dims(1, 2)
            .reshape([h, bk * g, keys]);
        bias + mask
    }
}

/// A pre-norm encoder layer: banded causal self-attention, then the feed-forward block.
#[derive(Module, Debug)]
pub struct BandedLayer {
    pub norm_attention: LayerNorm,
    pub attention: BandedAttention,
    pub norm_ff: LayerNorm,
    pub ff: PositionWiseFeedForward,
}

impl BandedLayer {
    /// `[batch, time, d_model]` → the same shape.
    fn forward(&self, x: Tensor<3>, p: f64, mut rng: Option<&mut ModelRng>) -> Tensor<3> {
        let [batch, time, d] = x.dims();
        let y = self.norm_attention.forward(x.clone());
        let a = self
            .attention
            .forward(y.clone().reshape([batch, time, 1, d]), y)
            .reshape([batch, time, d]);
        let x = x + dropout(a, p, rng.as_deref_mut());
        let f = self.ff.forward(self.norm_ff.forward(x.clone()));
        x + dropout(f, p, rng)
    }
}

/// A pre-norm decoder layer: the step's queries attend to the last encoded tokens.
#[derive(Module, Debug)]
pub struct QueryLayer {
    pub norm: LayerNorm,
    pub attention: BandedAttention,
}

/// Banded encoder over the crop, per-step learned queries over the last encoded tokens.
#[derive(Module, Debug)]
pub struct BandedTransformer {
    /// Features → `d_model`, per input sample.
    pub embed: Linear,
    pub encoder: Vec<BandedLayer>,
    pub encoder_norm: LayerNorm,
    /// Learned decoder queries, `[queries, d_model]`.
    pub queries: Param<Tensor<2>>,
    pub decoder: Vec<QueryLayer>,
    pub head_norm: LayerNorm,
    /// `d_model` → class logits of the query's offsets.
    pub head: Linear,
    pub input_window: usize,
    pub target_half: usize,
    pub n_classes: usize,
    pub dropout: f64,
    pub predict_chunk: usize,
    pub offsets_per_query: usize,
}

impl BandedTransformer {
    /// Logits of the target window for a batch of input windows, each encoded on its own (the
    /// reference the crop pass equals): `[windows, M+1, features]` → `[windows, 2N+1,
    /// classes]`.
    pub fn forward_windows(&self, windows: Tensor<3>, rng: Option<&mut ModelRng>) -> Tensor<3> {
        let [n, m1, _] = windows.dims();
        let w = 2 * self.target_half + 1;
        self.forward_tail(windows.swap_dims(1, 2), m1 - 1, rng)
            .reshape([n, w, self.n_classes])
    }

    /// Number of trainable scalars.
    pub fn parameter_count(&self) -> usize {
        self.num_params()
    }
}

impl BandedTransformer {
    /// Logits `[batch, time − skip, 2N+1, classes]` of the steps `skip..` of `[batch, features,
    /// time]` (the [`SequenceNet`](crate::net::SequenceNet) contract [`super::TransformerNet`]
    /// implements).
    pub fn forward_tail(
        &self,
        x: Tensor<3>,
        skip: usize,
        mut rng: Option<&mut ModelRng>,
    ) -> Tensor<4> {
        let time = x.dims()[2];
        let m = self.input_window - 1;
        let steps = time.saturating_sub(skip);
        let w = 2 * self.target_half + 1;
        // Zeros in front where the stretch has less than M samples before its first step.
        let pad = m.saturating_sub(skip);
        let x = if pad > 0 {
            x.pad([(0, 0), (0, 0), (pad, 0)], PadMode::Constant(0.0))
        } else {
            x
        };
        // The first output step, in the padded stretch, and how far back each stage reaches.
        let first = pad + skip;
        let decoder_band = self.decoder.first().map_or(0, |l| l.attention.band);
        let mut reach: usize =
            self.encoder.iter().map(|l| l.attention.band).sum::<usize>() + decoder_band;
        // Tokens from `first − reach` are all any output depends on.
        let start = first - reach;
        let tokens = self
            .embed
            .forward(x.narrow(2, start, pad + time - start).swap_dims(1, 2));
        let mut h = dropout(tokens, self.dropout, rng.as_deref_mut());
        let mut offset = start; // padded position of h's first token
        for layer in &self.encoder {
            h = layer.forward(h, self.dropout, rng.as_deref_mut());
            // Keep only the tokens the later stages still read.
            reach -= layer.attention.band;
            let keep_from = first - reach;
            if keep_from > offset {
                let len = h.dims()[1];
                h = h.narrow(1, keep_from - offset, len - (keep_from - offset));
                offset = keep_from;
            }
        }
        let memory = self.encoder_norm.forward(h);
        let [_, mem_len, d] = memory.dims();
        let [g, _] = self.queries.dims();
        let mut q = self.queries.val().reshape([1, 1, g, d]);
        for layer in &self.decoder {
            let a = layer
                .attention
                .forward(layer.norm.forward(q.clone()), memory.clone());
            q = q + dropout(a, self.dropout, rng.as_deref_mut());
        }
        // `q` is [B, mem_len, G, d] (memory from `first − r_d`): the last `steps` are outputs.
        let q = q.narrow(1, mem_len - steps, steps);
        let q = dropout(self.head_norm.forward(q), self.dropout, rng);
        super::offset_logits(&self.head, q, self.offsets_per_query, w, self.n_classes)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Architecture;
    use crate::net::SequenceNet;
    use crate::testutil::{toy_sequence, untrained};
    use crate::transformer::testing::{device, max_diff, values};
    use crate::transformer::{TransformerDesign, TransformerNet};
    use rand::SeedableRng;

    /// Input window 9 (M = 8): bands 3 and 3 in the encoder, 2 in the decoder.
    fn small() -> TransformerConfig {
        crate::transformer::testing::small(Some(TransformerDesign::Banded), 2)
    }

    fn banded(cfg: &TransformerConfig, seed: u64) -> BandedTransformer {
        match cfg.init_seeded(&device(), seed).expect("valid") {
            TransformerNet::Banded(n) => n,
            TransformerNet::PerWindow(_) => panic!("asked for the banded design"),
        }
    }

    fn input(features: usize, time: usize, seed: u64) -> Vec<f32> {
        let mut rng = ModelRng::seed_from_u64(seed);
        (0..features * time)
            .map(|_| rand::Rng::random_range(&mut rng, -1.5f32..1.5))
            .collect()
    }

    #[test]
    fn output_shapes_are_the_tcn_contract() {
        let net = banded(&small(), 0);
        let x = Tensor::<3>::from_data(TensorData::new(input(2, 40, 1), [2, 2, 20]), &device());
        assert_eq!(net.forward_tail(x.clone(), 0, None).dims(), [2, 20, 7, 3]);
        assert_eq!(net.forward_tail(x.clone(), 8, None).dims(), [2, 12, 7, 3]);
        assert_eq!(net.forward_tail(x, 13, None).dims(), [2, 7, 7, 3]);
        let windows = Tensor::<3>::zeros([4, 9, 2], &device());
        assert_eq!(net.forward_windows(windows, None).dims(), [4, 7, 3]);
        // The default layout: 11 queries of 11 offsets, exactly the 121 offsets.
        let net = banded(
            &TransformerConfig::new(2).with_design(Some(TransformerDesign::Banded)),
            0,
        );
        let x = Tensor::<3>::zeros([1, 2, 70], &device());
        assert_eq!(net.forward_tail(x, 56, None).dims(), [1, 14, 121, 3]);
    }

    /// The crop pass at every step equals that step's window encoded on its own (zeros before
    /// the start), for a stretch longer than several attention blocks; a tail with history
    /// equals the same steps of the full pass.
    #[test]
    fn the_crop_pass_equals_encoding_every_window_on_its_own() {
        for cfg in [
            small(),
            small().with_encoder_layers(1).with_decoder_layers(1),
            small().with_input_window(25).with_encoder_layers(3),
        ] {
            let net = banded(&cfg, 3);
            let (f, time, m1) = (2, 45, cfg.input_window);
            let x = input(f, time, 7);
            let full = values(net.forward_tail(
                Tensor::<3>::from_data(TensorData::new(x.clone(), [1, f, time]), &device()),
                0,
                None,
            ));
            // One window per step, oldest sample first, zeros before the sequence.
            let mut windows = vec![0f32; time * m1 * f];
            for t in 0..time {
                for k in 0..m1 {
                    let Some(s) = (t + k + 1).checked_sub(m1) else {
                        continue;
                    };
                    for c in 0..f {
                        windows[(t * m1 + k) * f + c] = x[c * time + s];
                    }
                }
            }
            let per_window = values(net.forward_windows(
                Tensor::<3>::from_data(TensorData::new(windows, [time, m1, f]), &device()),
                None,
            ));
            let d = max_diff(&full, &per_window);
            assert!(
                d < 1e-5,
                "crop pass differs from the per-window pass by {d}"
            );
            // A tail: steps `at..` of the full pass from samples `at − M..` with skip M.
            let m = m1 - 1;
            let at = m + 6;
            let from = at - m;
            let mut part = Vec::new();
            for c in 0..f {
                part.extend_from_slice(&x[c * time + from..(c + 1) * time]);
            }
            let tail = values(net.forward_tail(
                Tensor::<3>::from_data(TensorData::new(part, [1, f, time - from]), &device()),
                m,
                None,
            ));
            let per_step = 7 * 3;
            let d = max_diff(&full[at * per_step..], &tail);
            assert!(d < 1e-5, "the tail differs from the full pass by {d}");
        }
    }

    /// Changing the input at `t0` leaves every step before `t0`, and every step after
    /// `t0 + M`, bit for bit as it was, and changes step `t0`.
    #[test]
    fn a_step_reads_exactly_its_input_window() {
        let net = banded(&small(), 5);
        let (f, time, m) = (2, 40, 8);
        let base = input(f, time, 2);
        let run = |x: Vec<f32>| {
            values(net.forward_tail(
                Tensor::<3>::from_data(TensorData::new(x, [1, f, time]), &device()),
                0,
                None,
            ))
        };
        let before = run(base.clone());
        let per_step = 7 * 3;
        for t0 in [0, 13, 17, 31] {
            let mut changed = base.clone();
            changed[t0] += 2.0; // feature 0 at t0
            let after = run(changed);
            assert_eq!(before[..t0 * per_step], after[..t0 * per_step], "t0 {t0}");
            let end = (t0 + m + 1).min(time);
            assert_eq!(before[end * per_step..], after[end * per_step..], "t0 {t0}");
            assert_ne!(
                before[t0 * per_step..(t0 + 1) * per_step],
                after[t0 * per_step..(t0 + 1) * per_step]
            );
        }
    }

    /// Both layouts against a plain loop over the band (per batch, step, query and head), with
    /// queries broadcast over batch and time as the decoder's first layer sends them.
    #[test]
    fn both_attention_layouts_equal_a_plain_loop() {
        let (batch, time, d, heads, g) = (2, 23, 8, 2, 3);
        let dh = d / heads;
        for band in [0, 3, 5, 11] {
            let mut rng = ModelRng::seed_from_u64(band as u64);
            let cfg = small().with_decoder_queries(g);
            let mut att = banded(&cfg, 1).decoder.remove(0).attention;
            // Another band (and block) than the configuration's, and a random lag bias.
            att.band = band;
            att.block = band.max(MIN_BLOCK);
            att.lag_bias = uniform_param([heads, g, band + 1], 1.0, &mut rng, &device());
            let memory = crate::init::uniform_tensor([batch, time, d], 1.0, &mut rng, &device());
            let queries = crate::init::uniform_tensor([1, 1, g, d], 1.0, &mut rng, &device());
            let shifted = values(att.forward_shifted(queries.clone(), memory.clone()));
            let blocked = values(att.forward_blocked(queries.clone(), memory.clone()));
            // The reference: projections, then per (b, t, query, head) a softmax over the band.
            let q = values(att.query.forward(queries)); // [g][d]
            let k = values(att.key.forward(memory.clone())); // [b][t][d]
            let v = values(att.value.forward(memory));
            let bias = values(att.lag_bias.val());
            let mut mixed = vec![0f32; batch * time * g * d];
            for b in 0..batch {
                for t in band..time {
                    for qi in 0..g {
                        for h in 0..heads {
                            let scores: Vec<f32> = (0..=band)
                                .map(|lag| {
                                    let s = t - lag;
                                    let dot: f32 = (0..dh)
                                        .map(|e| {
                                            q[qi * d + h * dh + e]
                                                * k[(b * time + s) * d + h * dh + e]
                                        })
                                        .sum();
                                    dot / (dh as f32).sqrt() + bias[(h * g + qi) * (band + 1) + lag]
                                })
                                .collect();
                            let max = scores.iter().copied().fold(f32::MIN, f32::max);
                            let total: f32 = scores.iter().map(|s| (s - max).exp()).sum();
                            for (lag, sc) in scores.iter().enumerate() {
                                let p = (sc - max).exp() / total;
                                let s = t - lag;
                                for e in 0..dh {
                                    mixed[((b * time + t) * g + qi) * d + h * dh + e] +=
                                        p * v[(b * time + s) * d + h * dh + e];
                                }
                            }
                        }
                    }
                }
            }
            let want = values(att.output.forward(Tensor::<4>::from_data(
                TensorData::new(mixed, [batch, time, g, d]),
                &device(),
            )));
            // Steps before `band` see zero keys by design; callers never read them.
            for (layout, got) in [("shifted", &shifted), ("blocked", &blocked)] {
                for b in 0..batch {
                    for t in band..time {
                        let at = ((b * time + t) * g) * d;
                        let dd = max_diff(&got[at..at + g * d], &want[at..at + g * d]);
                        assert!(dd < 1e-5, "{layout}: band {band}, b {b}, t {t}: {dd}");
                    }
                }
            }
        }
    }

    #[test]
    fn every_parameter_gets_a_gradient() {
        let device = Device::flex().autodiff();
        let mut rng = ModelRng::seed_from_u64(0);
        let net = small().init(&device, &mut rng).expect("valid");
        let x = crate::init::uniform_tensor([2, 2, 30], 1.0, &mut rng, &device);
        let onehot = Tensor::<4>::ones([2, 22, 7, 3], &device);
        let loss =
            crate::loss::target_window_loss(net.forward_tail(x, 8, Some(&mut rng)), onehot, 1);
        struct Count(usize);
        impl burn::module::ModuleVisitor for Count {
            fn visit_float<const D: usize>(&mut self, _: &Param<Tensor<D>>) {
                self.0 += 1;
            }
        }
        let mut c = Count(0);
        net.visit(&mut c);
        let grads = burn::optim::GradientsParams::from_grads(loss.backward(), &net);
        assert_eq!(grads.len(), c.0);
    }

    #[test]
    fn saved_models_predict_the_same_after_loading() {
        let seq = toy_sequence("s", "u1", 150, 4);
        let one = untrained(Architecture::Transformer(small()), 9);
        let a = one.predict_sequence(&seq).expect("predicts");

        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("model");
        let model = crate::Predictor::Net(one);
        model.save(&path).expect("saves");
        let config: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(path.join(crate::artifact::CONFIG_FILE)).expect("config"),
        )
        .expect("json");
        assert_eq!(config["architecture"]["design"], "banded");
        let loaded = crate::Predictor::load(&path).expect("loads");
        let Some(net) = loaded.network() else {
            panic!("a network")
        };
        let crate::model::Network::Transformer(tf) = &net.network else {
            panic!("a transformer")
        };
        assert_eq!(tf.design(), TransformerDesign::Banded);
        let after = loaded.predict_sequence(&seq).expect("predicts");
        let bits = |v: &[f32]| v.iter().map(|p| p.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a), bits(&after));
        assert_eq!(loaded.model_card(), model.model_card());
        assert!(
            model.model_card().contains("banded design"),
            "{}",
            model.model_card()
        );
        // Its weights do not load as the per-window design.
        let per_window = crate::transformer::window::init(
            &small().with_design(None),
            &device(),
            &mut ModelRng::seed_from_u64(0),
        );
        let record = burn::store::ModuleRecord::load(path.join(crate::artifact::WEIGHTS_FILE))
            .expect("record");
        assert!(per_window.try_load_record(record).is_err());
    }

    #[test]
    fn a_tiny_run_learns_the_toy_classes() {
        let train: Vec<gaitcast_data::Sequence> = (0..4)
            .map(|i| toy_sequence(&format!("t{i}"), &format!("u{}", i % 2), 400, 20 + i))
            .collect();
        let refs: Vec<&gaitcast_data::Sequence> = train.iter().collect();
        let arch = Architecture::Transformer(
            TransformerConfig::new(2)
                .with_input_window(17)
                .with_d_model(16)
                .with_n_heads(2)
                .with_d_ff(32)
                .with_encoder_layers(1)
                .with_decoder_layers(1)
                .with_decoder_queries(1)
                .with_target_half(2)
                .with_design(Some(TransformerDesign::Banded)),
        );
        let cfg = crate::TrainConfig::new()
            .with_batch_size(4)
            .with_crop_len(96)
            .with_lr(1e-2)
            .with_max_epochs(6)
            .with_val_auroc(false);
        let out = crate::Training::new(&arch, &crate::testutil::features(), &refs, &[], &cfg)
            .run()
            .expect("trains");
        let losses: Vec<f64> = out.log.epochs.iter().map(|e| e.train_loss).collect();
        let chance = 3f64.ln();
        let last = *losses.last().expect("epochs ran");
        // The classes are visible in amplitude and cadence: well below chance, and falling.
        assert!(
            last < 0.6 * chance,
            "losses {losses:?} against ln 3 = {chance:.3}"
        );
        assert!(last < losses[0], "losses {losses:?}");
    }
}
