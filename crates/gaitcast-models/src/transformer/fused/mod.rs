//! The banded design's training step written out by hand (`TrainKernel::Fused`, one decoder
//! layer): the embedding, every encoder layer ([`encoder`]), the decoder layer, the head and the
//! loss, forward and backward, per batch element over plain buffers.
//!
//! Where burn spends a banded step (`examples/banded_profile.rs`, batch 32 × (56 + 512)):
//! the decoder layer and the head with the loss are about half of it, the encoder a third. The
//! decoder's tensors are `[batch, steps, heads, queries, lags]`, 15 M scores at the TCN's shape,
//! and burn computes them as a batched product of 72 k tiny matrices (11 × 8 by 8 × 19), each
//! materialised with its softmax, its backward and the shifted key and value stacks. By hand:
//!
//! - The first decoder layer's queries are learned constants, the same at every step, so each
//!   (head, query) score of a key is a fixed linear function of the memory token:
//!   `q_{g,h} · (W_k m + b_k)_h = m · A_{(h,g)} + c_{(h,g)}`. One product of the memory with
//!   `A` (`[d_model, heads · queries]`) gives every token's scores once; a step's scores are
//!   those of the `r_d + 1` tokens of its band plus the lag bias. No key is ever formed, and
//!   the backward goes through `A` and `c` back to `W_k`, `b_k` and the queries.
//! - The softmax, the weighted sum of the values and its backward run per step over the band
//!   (19 lags × 8 values a head), in plain loops compiled inside `pulp`'s AVX2+FMA context (the
//!   element-wise parts vectorise there; the 8-value dot products stay scalar).
//! - Every linear layer and its gradients are products over all the batch element's rows
//!   ([`crate::fast`]'s register-blocked kernels); the loss is taken in place on the logits,
//!   which become their gradient.
//!
//! The result goes back into burn as a surrogate scalar, `Σ_p p · ∂L/∂p` over every parameter
//! `p`: its gradient is exactly the loss's, so burn's AdamW steps every parameter as before and
//! the network stays an ordinary [`BandedTransformer`].
//!
//! Dropout masks are drawn from the caller's generator in the burn path's order and element
//! order (the embedding's, each encoder layer's two, then `[batch][memory position][query]
//! [d_model]` after the decoder's attention and `[batch][step][query][d_model]` after the head's
//! norm), so a seed gives the same training on both kernels up to float rounding. Batch
//! elements run on their own threads and their parameter gradients are added in batch order:
//! the result does not depend on the number of threads.
//!
//! The files: `layers` (products, linear layers, norms, attention over a band, dropout's
//! flags, each with its backward), `encoder`, `decoder` (the decoder layer, the head and the
//! loss, and the query side's backward), `surrogate` (the gradients handed back to burn); this
//! one runs a batch: its geometry, its dropout masks, its elements on threads.

use burn::prelude::*;

use super::banded::BandedTransformer;
use crate::error::{ModelError, Result};
use crate::fast::kernels::threads;
use crate::init::ModelRng;
use crate::simd::{Fused, Op, dispatch};
use decoder::{Partial, Shared, decode_forward, element};
use layers::{keep_flags, values};

mod decoder;
mod encoder;
mod layers;
mod surrogate;

/// The loss of one batch and the surrogate whose gradient is the loss's gradient.
pub(crate) struct FusedLoss {
    /// Mean cross-entropy over the batch's targets (0 without targets).
    pub mean: f64,
    /// `Σ_p p · g_p` on the autodiff device; `None` when the loss is not finite.
    pub surrogate: Option<Tensor<1>>,
}

/// One batch element, forward and backward through the encoder ([`encoder`]) and the
/// decoder, head and loss ([`element`]), on the best lanes.
struct ElementOp<'a> {
    s: &'a Shared,
    encoder: &'a encoder::Encoder,
    /// Channels-last input `[steps + reach][features]`.
    input: Vec<f32>,
    encoder_masks: encoder::Masks<'a>,
    targets: &'a [i8],
    mask_a: Option<&'a [u8]>,
    mask_h: Option<&'a [u8]>,
    inv_count: f32,
}

impl Op for ElementOp<'_> {
    type Out = (Partial, encoder::EncoderGrad);
    #[inline(always)]
    fn run<L: Fused>(self, _l: L) -> Self::Out {
        let (memory, cache) = self.encoder.forward(self.input, &self.encoder_masks);
        let mut d_memory = vec![0f32; memory.len()];
        let part = element(
            self.s,
            &memory,
            self.targets,
            self.mask_a,
            self.mask_h,
            self.inv_count,
            &mut d_memory,
        );
        let grads = self.encoder.backward(&cache, d_memory, &self.encoder_masks);
        (part, grads)
    }
}

/// One batch element forward only, without dropout: its logits `[steps][queries][pc]`.
struct ForwardOp<'a> {
    s: &'a Shared,
    encoder: &'a encoder::Encoder,
    /// Channels-last input `[steps + reach][features]`.
    input: Vec<f32>,
    masks: &'a encoder::Masks<'a>,
}

impl Op for ForwardOp<'_> {
    type Out = Vec<f32>;
    #[inline(always)]
    fn run<L: Fused>(self, _l: L) -> Self::Out {
        let (memory, _) = self.encoder.forward(self.input, self.masks);
        decode_forward(self.s, &memory, None, None).z
    }
}

/// `run(b)` for every batch element `b` in `0..batch`, threads over contiguous runs of them,
/// the results in batch order (so what is summed from them does not depend on the threads).
fn per_element<T: Send>(batch: usize, run: impl Fn(usize) -> T + Sync) -> Vec<T> {
    let n_threads = threads().clamp(1, batch.max(1));
    let per = batch.div_ceil(n_threads).max(1);
    std::thread::scope(|scope| {
        let run = &run;
        let handles: Vec<_> = (0..batch)
            .step_by(per)
            .map(|b0| scope.spawn(move || (b0..(b0 + per).min(batch)).map(run).collect::<Vec<_>>()))
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().expect("a batch element's thread panicked"))
            .collect()
    })
}

/// Where a batch's stretch puts the tokens: the input `[batch, features, time]` read
/// channels-last per element, zeros before the stretch (as `forward_tail` pads it).
struct Geometry {
    batch: usize,
    features: usize,
    time: usize,
    steps: usize,
    window: usize,
    pad: usize,
    /// The padded position of the first token any output depends on.
    start: usize,
    /// Tokens per batch element, and memory positions after the encoder.
    n0: usize,
    mem_len: usize,
    /// The input's values, `[batch][features][time]`.
    xv: Vec<f32>,
}

impl Geometry {
    /// Batch element `b`'s input, channels-last `[n0][features]`.
    fn input(&self, b: usize) -> Vec<f32> {
        let (features, time) = (self.features, self.time);
        let mut v = vec![0f32; self.n0 * features];
        for p in 0..self.n0 {
            let Some(t) = (self.start + p).checked_sub(self.pad) else {
                continue;
            };
            for f in 0..features {
                v[p * features + f] = self.xv[(b * features + f) * time + t];
            }
        }
        v
    }
}

/// A batch's dropout masks (keep flags), drawn in the burn path's order: the embedding, each
/// encoder layer's attention and feed-forward block (over that layer's input positions), the
/// decoder's attention (`[batch][memory position][query][d_model]`), the head's norm
/// (`[batch][step][query][d_model]`); none without a generator. Each element reads its share.
struct Dropout {
    drawn: Option<Drawn>,
    /// Input positions of each encoder layer.
    layer_lens: Vec<usize>,
    /// Per batch element: tokens (`n0 · d`), decoder positions (`mem_len · queries · d`),
    /// head rows (`steps · queries · d`), and `d`.
    n0: usize,
    mem: usize,
    rows: usize,
    d: usize,
    scale: f32,
}

struct Drawn {
    embed: Vec<u8>,
    layers: Vec<(Vec<u8>, Vec<u8>)>,
    attention: Vec<u8>,
    head: Vec<u8>,
}

impl Dropout {
    /// The masks of a batch of `geo` (`d` wide, `queries` decoder queries), keeping each
    /// value with probability `keep`, drawn from `rng`.
    fn draw(
        rng: Option<&mut ModelRng>,
        keep: f32,
        encoder: &encoder::Encoder,
        geo: &Geometry,
        d: usize,
        queries: usize,
    ) -> Self {
        let (batch, n0, qd) = (geo.batch, geo.n0, queries * d);
        let layer_lens: Vec<usize> = encoder
            .bands()
            .scan(n0, |n, r| {
                let here = *n;
                *n -= r;
                Some(here)
            })
            .collect();
        let (mem, rows) = (geo.mem_len * qd, geo.steps * qd);
        let drawn = rng.map(|rng| {
            let embed = keep_flags(batch * n0 * d, keep, rng);
            let layers: Vec<(Vec<u8>, Vec<u8>)> = layer_lens
                .iter()
                .map(|&n| {
                    let a = keep_flags(batch * n * d, keep, rng);
                    (a, keep_flags(batch * n * d, keep, rng))
                })
                .collect();
            let attention = keep_flags(batch * mem, keep, rng);
            let head = keep_flags(batch * rows, keep, rng);
            Drawn {
                embed,
                layers,
                attention,
                head,
            }
        });
        Self {
            drawn,
            layer_lens,
            n0,
            mem,
            rows,
            d,
            scale: 1.0 / keep,
        }
    }

    /// Batch element `b`'s encoder masks.
    fn encoder(&self, b: usize) -> encoder::Masks<'_> {
        let d = self.d;
        encoder::Masks {
            embed: self
                .drawn
                .as_ref()
                .map(|m| &m.embed[b * self.n0 * d..(b + 1) * self.n0 * d]),
            layers: self
                .layer_lens
                .iter()
                .enumerate()
                .map(|(l, &n)| match &self.drawn {
                    Some(m) => (
                        Some(&m.layers[l].0[b * n * d..(b + 1) * n * d]),
                        Some(&m.layers[l].1[b * n * d..(b + 1) * n * d]),
                    ),
                    None => (None, None),
                })
                .collect(),
            scale: self.scale,
        }
    }

    /// Batch element `b`'s mask after the decoder's attention.
    fn attention(&self, b: usize) -> Option<&[u8]> {
        let m = self.drawn.as_ref()?;
        Some(&m.attention[b * self.mem..(b + 1) * self.mem])
    }

    /// Batch element `b`'s mask after the head's norm.
    fn head(&self, b: usize) -> Option<&[u8]> {
        let m = self.drawn.as_ref()?;
        Some(&m.head[b * self.rows..(b + 1) * self.rows])
    }
}

impl BandedTransformer {
    /// Whether [`fused_loss`](Self::fused_loss) computes this network's step: one decoder
    /// layer (the design's default). Deeper decoders train through burn.
    pub(crate) fn fused_fits(&self) -> bool {
        self.decoder.len() == 1
    }

    /// The one decoder layer the fused forms need.
    fn single_decoder(&self) -> Result<&super::banded::QueryLayer> {
        match self.decoder.as_slice() {
            [layer] => Ok(layer),
            _ => Err(ModelError::Config(
                "the fused banded step needs exactly one decoder layer".into(),
            )),
        }
    }

    /// The stretch's geometry for input `x` with outputs from `skip` (see `forward_tail`).
    fn geometry(
        &self,
        x: Tensor<3>,
        skip: usize,
        encoder: &encoder::Encoder,
        band: usize,
    ) -> Result<Geometry> {
        let [batch, features, time] = x.dims();
        let steps = time.saturating_sub(skip);
        let m = self.input_window - 1;
        let reach = encoder.reach() + band;
        // As `encode` does: zeros in front where the stretch has less than M samples of
        // history, tokens from `reach` positions before the first output step.
        let pad = m.saturating_sub(skip);
        let first = pad + skip;
        if reach > first {
            return Err(ModelError::Training(format!(
                "the bands reach {reach} samples back, the input holds {first} before its first step"
            )));
        }
        let start = first - reach;
        let n0 = pad + time - start;
        let mem_len = n0 - encoder.reach();
        if mem_len < steps + band {
            return Err(ModelError::Training(format!(
                "memory of {mem_len} positions for {steps} steps and a band of {band}"
            )));
        }
        Ok(Geometry {
            batch,
            features,
            time,
            steps,
            window: 2 * self.target_half + 1,
            pad,
            start,
            n0,
            mem_len,
            xv: values(x, "the input")?,
        })
    }

    /// The logits of `x` (`[batch, features, time]`, outputs from `skip`) without dropout, as
    /// `forward_tail(x, skip, None)` gives them up to float rounding, flattened
    /// `[batch][steps][2N+1][classes]`: the fused step's forward alone, for validation. Batch
    /// elements run on their own threads; the result does not depend on their number. The
    /// network must [`fused_fits`](Self::fused_fits).
    pub(crate) fn fused_logits(&self, x: Tensor<3>, skip: usize) -> Result<Vec<f32>> {
        let layer = self.single_decoder()?;
        let encoder = encoder::Encoder::read(self)?;
        let geo = self.geometry(x, skip, &encoder, layer.attention.band)?;
        let (shared, _) = self.shared(layer, &geo, 1.0)?;
        let no_masks = encoder::Masks {
            embed: None,
            layers: encoder.bands().map(|_| (None, None)).collect(),
            scale: 1.0,
        };
        let (steps, window, classes) = (geo.steps, geo.window, self.n_classes);
        let element_len = steps * window * classes;
        let (shared, encoder, geo, no_masks) = (&shared, &encoder, &geo, &no_masks);
        let run = |b: usize| {
            dispatch(ForwardOp {
                s: shared,
                encoder,
                input: geo.input(b),
                masks: no_masks,
            })
        };
        let batch = geo.batch;
        let parts = per_element(batch, run);
        let mut out = Vec::with_capacity(batch * element_len);
        let per_step = shared.queries * shared.pc;
        for z in parts {
            for o in 0..steps {
                out.extend_from_slice(&z[o * per_step..][..window * classes]);
            }
        }
        Ok(out)
    }

    /// The training loss of `x` (`[batch, features, time]`, outputs from `skip`) against
    /// `targets` (`[batch][steps][2N+1]`, −1 for none), with dropout from `rng`, and its
    /// surrogate (see the module docs). The network must be on the autodiff device and
    /// [`fused_fits`](Self::fused_fits).
    pub(crate) fn fused_loss(
        &self,
        x: Tensor<3>,
        skip: usize,
        targets: &[i8],
        rng: Option<&mut ModelRng>,
    ) -> Result<FusedLoss> {
        let layer = self.single_decoder()?;
        let encoder = encoder::Encoder::read(self)?;
        let geo = self.geometry(x, skip, &encoder, layer.attention.band)?;
        let (batch, steps, window) = (geo.batch, geo.steps, geo.window);
        if targets.len() != batch * steps * window {
            return Err(ModelError::Training(format!(
                "{} targets for a batch of {batch} × {steps} steps × {window} offsets",
                targets.len()
            )));
        }
        let count = targets.iter().filter(|&&y| y >= 0).count();
        let keep = (1.0 - self.dropout) as f32;
        let (shared, side) = self.shared(layer, &geo, 1.0 / keep)?;
        let rng = rng.filter(|_| self.dropout > 0.0);
        let dropout = Dropout::draw(rng, keep, &encoder, &geo, shared.d, shared.queries);

        // Every batch element on its own, threads over contiguous runs of them; their
        // gradients are added in batch order.
        let inv_count = if count == 0 { 0.0 } else { 1.0 / count as f32 };
        let (shared, encoder_ref, dropout) = (&shared, &encoder, &dropout);
        let run = |b: usize| {
            dispatch(ElementOp {
                s: shared,
                encoder: encoder_ref,
                input: geo.input(b),
                encoder_masks: dropout.encoder(b),
                targets: &targets[b * steps * window..(b + 1) * steps * window],
                mask_a: dropout.attention(b),
                mask_h: dropout.head(b),
                inv_count,
            })
        };
        let parts = per_element(batch, run);
        let mut parts = parts.into_iter();
        let Some((mut total, mut enc)) = parts.next() else {
            return Err(ModelError::Training("an empty batch".into()));
        };
        for (part, e) in parts {
            total.add(&part);
            enc.add(&e);
        }
        let mean = if count == 0 {
            0.0
        } else {
            total.loss / count as f64
        };
        // Without targets every gradient is zero and AdamW still steps (its weight decay), as
        // on the burn path.
        if !mean.is_finite() {
            return Ok(FusedLoss {
                mean,
                surrogate: None,
            });
        }
        let query = side.backward(shared, &mut total);
        Ok(FusedLoss {
            mean,
            surrogate: Some(self.surrogate(layer, query, total, enc)),
        })
    }
}

#[cfg(test)]
mod tests;
