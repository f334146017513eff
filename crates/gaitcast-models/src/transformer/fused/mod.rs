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

use burn::prelude::*;
use rand::Rng;

use super::banded::BandedTransformer;

mod encoder;
use crate::error::{ModelError, Result};
use crate::fast::gemm::{self, Dense};
use crate::fast::kernels::{col_sums, threads};
use crate::init::ModelRng;
use crate::simd::{Fused, Op, dispatch};

/// burn's `LayerNormConfig` default, which the banded design's norms are built with.
const LN_EPSILON: f32 = 1e-5;

/// The loss of one batch and the surrogate whose gradient is the loss's gradient.
pub(crate) struct FusedLoss {
    /// Mean cross-entropy over the batch's targets (0 without targets).
    pub mean: f64,
    /// `Σ_p p · g_p` on the autodiff device; `None` when the loss is not finite.
    pub surrogate: Option<Tensor<1>>,
}

fn values<const D: usize>(t: Tensor<D>, what: &str) -> Result<Vec<f32>> {
    t.into_data()
        .try_to_vec::<f32>()
        .map_err(|e| ModelError::Training(format!("reading {what}: {e:?}")))
}

fn optional<const D: usize>(p: Option<Tensor<D>>, len: usize, what: &str) -> Result<Vec<f32>> {
    match p {
        Some(t) => values(t, what),
        None => Ok(vec![0.0; len]),
    }
}

/// `Σ p · g`, the surrogate term of one parameter.
fn term<const D: usize>(p: Tensor<D>, g: Vec<f32>) -> Tensor<1> {
    let dims = p.dims();
    let device = p.device();
    (p * Tensor::<D>::from_data(TensorData::new(g, dims), &device)).sum()
}

/// The surrogate terms of a linear layer.
fn linear_terms(terms: &mut Vec<Tensor<1>>, l: &burn::nn::Linear, dw: Vec<f32>, db: Vec<f32>) {
    terms.push(term(l.weight.val(), dw));
    if let Some(b) = &l.bias {
        terms.push(term(b.val(), db));
    }
}

/// The surrogate terms of a layer norm.
fn norm_terms(terms: &mut Vec<Tensor<1>>, n: &burn::nn::LayerNorm, dg: Vec<f32>, db: Vec<f32>) {
    terms.push(term(n.gamma.val(), dg));
    if let Some(b) = &n.beta {
        terms.push(term(b.val(), db));
    }
}

/// Keep flags of a dropout mask, drawn as [`crate::init::dropout_mask`] draws them.
fn keep_flags(n: usize, keep: f32, rng: &mut ModelRng) -> Vec<u8> {
    (0..n)
        .map(|_| u8::from(rng.random::<f32>() < keep))
        .collect()
}

/// `A·B` for A `[rows][k]`, B `[k][n]`.
fn product(a: &[f32], k: usize, b: &[f32], n: usize) -> Vec<f32> {
    let mut c = vec![0f32; a.len() / k * n];
    gemm::rows_block(&mut c, n, 0, &Dense { a, k }, b, false);
    c
}

/// `A·B + bias` (the bias added to every row).
fn affine(a: &[f32], k: usize, b: &[f32], bias: &[f32], n: usize) -> Vec<f32> {
    let mut c = product(a, k, b, n);
    for row in c.chunks_exact_mut(n) {
        for (x, y) in row.iter_mut().zip(bias) {
            *x += y;
        }
    }
    c
}

/// A linear layer's gradients from its input A (`k` wide, rows `a0..`) and its output's
/// gradient G (`n` wide): `(Aᵀ·G, column sums of G)`.
fn weight_grads(a: &[f32], k: usize, a0: usize, g: &[f32], n: usize) -> (Vec<f32>, Vec<f32>) {
    let len = g.len() / n;
    let mut dw = vec![0f32; k * n];
    gemm::tn_block(&mut dw, n, (0, k), a, k, g, n, &[(a0, 0, len)], false);
    let mut db = vec![0f32; n];
    col_sums(g, n, &mut db);
    (dw, db)
}

/// Attention over one band: the scores in `pr` become their softmax, and `out` (`dh` wide)
/// gains `Σ_l p_l · v[at(l)..][..dh]`.
#[inline(always)]
fn attend(pr: &mut [f32], v: &[f32], at: impl Fn(usize) -> usize, out: &mut [f32]) {
    let max = pr.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let mut total = 0f32;
    for z in pr.iter_mut() {
        *z = (*z - max).exp();
        total += *z;
    }
    let inv = 1.0 / total;
    let dh = out.len();
    for (l, p) in pr.iter_mut().enumerate() {
        *p *= inv;
        let w = *p;
        for (a, &x) in out.iter_mut().zip(&v[at(l)..][..dh]) {
            *a += w * x;
        }
    }
}

/// Back through [`attend`] with `dat` = ∂L/∂out: adds `p_l · dat` to `dv[at(l)..]` and writes
/// the scores' gradient ∂L/∂z_l into `ds`.
#[inline(always)]
fn attend_backward(
    pr: &[f32],
    dat: &[f32],
    v: &[f32],
    at: impl Fn(usize) -> usize,
    dv: &mut [f32],
    ds: &mut [f32],
) {
    let dh = dat.len();
    let mut dot = 0f32;
    for (l, &w) in pr.iter().enumerate() {
        let a = at(l);
        let dp: f32 = dat.iter().zip(&v[a..a + dh]).map(|(x, y)| x * y).sum();
        ds[l] = dp;
        dot += w * dp;
        for (g, &x) in dv[a..a + dh].iter_mut().zip(dat) {
            *g += w * x;
        }
    }
    for (d, &w) in ds.iter_mut().zip(pr) {
        *d = w * (*d - dot);
    }
}

/// Row-major transpose of a `[rows][cols]` matrix.
fn transpose(m: &[f32], rows: usize, cols: usize) -> Vec<f32> {
    let mut t = vec![0f32; m.len()];
    for r in 0..rows {
        for c in 0..cols {
            t[c * rows + r] = m[r * cols + c];
        }
    }
    t
}

/// A linear layer's weight `[in][out]`, its transpose and bias.
pub(super) struct Lin {
    w: Vec<f32>,
    w_t: Vec<f32>,
    b: Vec<f32>,
    n_in: usize,
    n_out: usize,
}

impl Lin {
    fn read(l: &burn::nn::Linear, what: &str) -> Result<Lin> {
        let [n_in, n_out] = l.weight.dims();
        let w = values(l.weight.val(), what)?;
        let b = optional(l.bias.as_ref().map(|b| b.val()), n_out, what)?;
        Ok(Lin {
            w_t: transpose(&w, n_in, n_out),
            w,
            b,
            n_in,
            n_out,
        })
    }

    fn forward(&self, a: &[f32]) -> Vec<f32> {
        affine(a, self.n_in, &self.w, &self.b, self.n_out)
    }

    /// `g · Wᵀ` into `out` (`+=` with `accumulate`).
    fn back(&self, g: &[f32], out: &mut [f32], accumulate: bool) {
        gemm::rows_block(
            out,
            self.n_in,
            0,
            &Dense {
                a: g,
                k: self.n_out,
            },
            &self.w_t,
            accumulate,
        );
    }
}

/// A layer norm's γ and β.
pub(super) struct Norm {
    gamma: Vec<f32>,
    beta: Vec<f32>,
}

impl Norm {
    fn read(n: &burn::nn::LayerNorm, d: usize, what: &str) -> Result<Norm> {
        Ok(Norm {
            gamma: values(n.gamma.val(), what)?,
            beta: optional(n.beta.as_ref().map(|b| b.val()), d, what)?,
        })
    }

    /// `(x̂, 1/σ, x̂·γ + β)` of every row.
    fn forward(&self, x: &[f32]) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
        let d = self.gamma.len();
        let mut xhat = vec![0f32; x.len()];
        let mut rstd = Vec::with_capacity(x.len() / d);
        let mut y = vec![0f32; x.len()];
        for ((row, xh), yr) in x
            .chunks_exact(d)
            .zip(xhat.chunks_exact_mut(d))
            .zip(y.chunks_exact_mut(d))
        {
            rstd.push(norm_row(row, xh).1);
            for j in 0..d {
                yr[j] = xh[j] * self.gamma[j] + self.beta[j];
            }
        }
        (xhat, rstd, y)
    }

    /// Back through the norm: `dy` becomes `dx` in place; `(dγ, dβ)` returned.
    fn backward(&self, dy: &mut [f32], xhat: &[f32], rstd: &[f32]) -> (Vec<f32>, Vec<f32>) {
        let d = self.gamma.len();
        let mut dg = vec![0f32; d];
        let mut db = vec![0f32; d];
        for ((row, xh), &r) in dy.chunks_exact_mut(d).zip(xhat.chunks_exact(d)).zip(rstd) {
            for j in 0..d {
                dg[j] += row[j] * xh[j];
                db[j] += row[j];
                row[j] *= self.gamma[j];
            }
            norm_row_backward(row, xh, r);
        }
        (dg, db)
    }
}

/// One row's layer norm into `out` (x̂); returns `(mean, 1/σ)`.
#[inline(always)]
fn norm_row(row: &[f32], out: &mut [f32]) -> (f32, f32) {
    let d = row.len() as f32;
    let mean = row.iter().sum::<f32>() / d;
    let var = row.iter().map(|&v| (v - mean) * (v - mean)).sum::<f32>() / d;
    let rstd = 1.0 / (var + LN_EPSILON).sqrt();
    for (o, &v) in out.iter_mut().zip(row) {
        *o = (v - mean) * rstd;
    }
    (mean, rstd)
}

/// The input gradient of a layer norm row from `dx̂` (already multiplied by γ), in place.
#[inline(always)]
fn norm_row_backward(dxhat: &mut [f32], xhat: &[f32], rstd: f32) {
    let d = dxhat.len() as f32;
    let m1 = dxhat.iter().sum::<f32>() / d;
    let m2 = dxhat.iter().zip(xhat).map(|(a, b)| a * b).sum::<f32>() / d;
    for (g, &x) in dxhat.iter_mut().zip(xhat) {
        *g = rstd * (*g - m1 - x * m2);
    }
}

/// What every batch element reads: sizes and the parameters in the layouts the loops want.
struct Shared {
    d: usize,
    heads: usize,
    dh: usize,
    queries: usize,
    lags: usize,
    /// Offsets × classes a query's head row holds.
    pc: usize,
    window: usize,
    classes: usize,
    /// Memory positions and output steps per batch element; outputs are the last `steps`.
    mem_len: usize,
    steps: usize,
    /// Dropout's scale for kept values.
    scale: f32,
    /// `[d][heads · queries]` and `[heads · queries]`: a token's scores per (head, query).
    a: Vec<f32>,
    a_t: Vec<f32>,
    c: Vec<f32>,
    value: Lin,
    output: Lin,
    /// `[heads][queries][lags]`.
    lag_bias: Vec<f32>,
    /// The learned queries `[queries][d]` (the residual stream before the layer).
    q0: Vec<f32>,
    head_norm: Norm,
    head: Lin,
}

/// One batch element's loss sum and parameter gradients.
struct Partial {
    loss: f64,
    d_a: Vec<f32>,
    d_c: Vec<f32>,
    d_wv: Vec<f32>,
    d_bv: Vec<f32>,
    d_wo: Vec<f32>,
    d_bo: Vec<f32>,
    d_bias: Vec<f32>,
    /// Residual-path gradient of the learned queries.
    d_q0: Vec<f32>,
    d_gamma_h: Vec<f32>,
    d_beta_h: Vec<f32>,
    d_wh: Vec<f32>,
    d_bh: Vec<f32>,
}

impl Partial {
    fn add(&mut self, o: &Partial) {
        self.loss += o.loss;
        for (a, b) in [
            (&mut self.d_a, &o.d_a),
            (&mut self.d_c, &o.d_c),
            (&mut self.d_wv, &o.d_wv),
            (&mut self.d_bv, &o.d_bv),
            (&mut self.d_wo, &o.d_wo),
            (&mut self.d_bo, &o.d_bo),
            (&mut self.d_bias, &o.d_bias),
            (&mut self.d_q0, &o.d_q0),
            (&mut self.d_gamma_h, &o.d_gamma_h),
            (&mut self.d_beta_h, &o.d_beta_h),
            (&mut self.d_wh, &o.d_wh),
            (&mut self.d_bh, &o.d_bh),
        ] {
            for (x, y) in a.iter_mut().zip(b) {
                *x += y;
            }
        }
    }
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

/// Mask value of flag `i` (1 without a mask).
#[inline(always)]
fn mask_at(mask: Option<&[u8]>, i: usize, scale: f32) -> f32 {
    match mask {
        Some(m) => f32::from(m[i]) * scale,
        None => 1.0,
    }
}

/// The decoder layer and the head forward for one batch element: `memory` `[mem_len][d]`,
/// the dropout masks of this element (`[mem_len][queries][d]` and `[steps][queries][d]`, none
/// at evaluation). What the backward reads, and the logits `[steps][queries][pc]` with the
/// head's bias (a step's first `window · classes` are its offsets × classes).
struct Decoded {
    v: Vec<f32>,
    p: Vec<f32>,
    att: Vec<f32>,
    xhat: Vec<f32>,
    rstd: Vec<f32>,
    hd: Vec<f32>,
    z: Vec<f32>,
}

#[inline(always)]
#[allow(clippy::needless_range_loop)]
fn decode_forward(
    s: &Shared,
    memory: &[f32],
    mask_a: Option<&[u8]>,
    mask_h: Option<&[u8]>,
) -> Decoded {
    let (d, heads, dh, g, lags) = (s.d, s.heads, s.dh, s.queries, s.lags);
    let (l_len, steps) = (s.mem_len, s.steps);
    let s0 = l_len - steps;
    let hg = heads * g;
    let rows = steps * g;

    // Every token's score per (head, query), and its values.
    let t = affine(memory, d, &s.a, &s.c, hg);
    let v = s.value.forward(memory);

    // Attention: probabilities `[steps][heads][queries][lags]`, attended `[steps · queries][d]`.
    let mut p = vec![0f32; steps * hg * lags];
    let mut att = vec![0f32; rows * d];
    for o in 0..steps {
        let pos = s0 + o;
        for h in 0..heads {
            for q in 0..g {
                let col = h * g + q;
                let bias = &s.lag_bias[col * lags..(col + 1) * lags];
                let pr = &mut p[((o * heads + h) * g + q) * lags..][..lags];
                for l in 0..lags {
                    pr[l] = t[(pos - l) * hg + col] + bias[l];
                }
                let out = &mut att[(o * g + q) * d + h * dh..][..dh];
                attend(pr, &v, |l| (pos - l) * d + h * dh, out);
            }
        }
    }

    // Output projection, residual, the head's norm and dropout.
    let a = product(&att, d, &s.output.w, d);
    let mut x1 = vec![0f32; rows * d];
    for o in 0..steps {
        for q in 0..g {
            let r = o * g + q;
            let base_a = ((s0 + o) * g + q) * d;
            for j in 0..d {
                let ma = mask_at(mask_a, base_a + j, s.scale);
                x1[r * d + j] = s.q0[q * d + j] + (a[r * d + j] + s.output.b[j]) * ma;
            }
        }
    }
    let (xhat, rstd, mut hd) = s.head_norm.forward(&x1);
    for (i, x) in hd.iter_mut().enumerate() {
        *x *= mask_at(mask_h, i, s.scale);
    }

    // The head, with its bias per query row of `pc` values.
    let mut z = product(&hd, d, &s.head.w, s.pc);
    for row in z.chunks_exact_mut(s.pc) {
        for (x, b) in row.iter_mut().zip(&s.head.b) {
            *x += b;
        }
    }
    Decoded {
        v,
        p,
        att,
        xhat,
        rstd,
        hd,
        z,
    }
}

/// Forward and backward of the decoder layer, the head and the loss for one batch element:
/// `memory` `[mem_len][d]`, `targets` `[steps][window]`, the masks of this element
/// (`[mem_len][queries][d]` and `[steps][queries][d]`). Writes `∂L/∂memory` into `d_memory`.
#[inline(always)]
#[allow(clippy::needless_range_loop)]
fn element(
    s: &Shared,
    memory: &[f32],
    targets: &[i8],
    mask_a: Option<&[u8]>,
    mask_h: Option<&[u8]>,
    inv_count: f32,
    d_memory: &mut [f32],
) -> Partial {
    let (d, heads, dh, g, lags) = (s.d, s.heads, s.dh, s.queries, s.lags);
    let (l_len, steps) = (s.mem_len, s.steps);
    let s0 = l_len - steps;
    let hg = heads * g;
    let rows = steps * g;
    let Decoded {
        v,
        p,
        att,
        xhat,
        rstd,
        hd,
        mut z,
    } = decode_forward(s, memory, mask_a, mask_h);

    // The loss in place: the logits become their gradient.
    let per_step = g * s.pc;
    let (c, w) = (s.classes, s.window);
    let mut loss = 0f64;
    let mut e = vec![0f32; c];
    for o in 0..steps {
        let zs = &mut z[o * per_step..(o + 1) * per_step];
        for (k, row) in zs.chunks_exact_mut(c).enumerate() {
            let y = if k < w { targets[o * w + k] } else { -1 };
            if y < 0 {
                row.fill(0.0);
                continue;
            }
            let y = y as usize;
            let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            let mut total = 0f32;
            for (ec, &x) in e.iter_mut().zip(row.iter()) {
                *ec = (x - max).exp();
                total += *ec;
            }
            loss += f64::from(max + total.ln() - row[y]);
            let inv = inv_count / total;
            for (x, &ec) in row.iter_mut().zip(&e) {
                *x = ec * inv;
            }
            row[y] -= inv_count;
        }
    }
    let dz = z;

    // Head backward.
    let (d_wh, d_bh) = weight_grads(&hd, d, 0, &dz, s.pc);
    let mut dx = vec![0f32; rows * d];
    s.head.back(&dz, &mut dx, false);

    // Dropout, norm backward, residual, dropout: `dx` becomes ∂L/∂x1, then ∂L/∂a.
    for (i, x) in dx.iter_mut().enumerate() {
        *x *= mask_at(mask_h, i, s.scale);
    }
    let (d_gamma_h, d_beta_h) = s.head_norm.backward(&mut dx, &xhat, &rstd);
    let mut d_q0 = vec![0f32; g * d];
    for o in 0..steps {
        for q in 0..g {
            let r = o * g + q;
            let row = &mut dx[r * d..(r + 1) * d];
            let base_a = ((s0 + o) * g + q) * d;
            for j in 0..d {
                d_q0[q * d + j] += row[j];
                row[j] *= mask_at(mask_a, base_a + j, s.scale);
            }
        }
    }
    let da = dx;
    let (d_wo, d_bo) = weight_grads(&att, d, 0, &da, d);
    let mut datt = vec![0f32; rows * d];
    s.output.back(&da, &mut datt, false);

    // Attention backward into the tokens' scores and values.
    let mut dt = vec![0f32; l_len * hg];
    let mut dv = vec![0f32; l_len * d];
    let mut d_bias = vec![0f32; hg * lags];
    let mut ds = vec![0f32; lags];
    for o in 0..steps {
        let pos = s0 + o;
        for h in 0..heads {
            for q in 0..g {
                let col = h * g + q;
                let pr = &p[((o * heads + h) * g + q) * lags..][..lags];
                let dat = &datt[(o * g + q) * d + h * dh..][..dh];
                attend_backward(pr, dat, &v, |l| (pos - l) * d + h * dh, &mut dv, &mut ds);
                let db = &mut d_bias[col * lags..(col + 1) * lags];
                for l in 0..lags {
                    db[l] += ds[l];
                    dt[(pos - l) * hg + col] += ds[l];
                }
            }
        }
    }

    // Back through the token products to the memory and their weights.
    let (d_a, d_c) = weight_grads(memory, d, 0, &dt, hg);
    let (d_wv, d_bv) = weight_grads(memory, d, 0, &dv, d);
    gemm::rows_block(d_memory, d, 0, &Dense { a: &dt, k: hg }, &s.a_t, false);
    s.value.back(&dv, d_memory, true);

    Partial {
        loss,
        d_a,
        d_c,
        d_wv,
        d_bv,
        d_wo,
        d_bo,
        d_bias,
        d_q0,
        d_gamma_h,
        d_beta_h,
        d_wh,
        d_bh,
    }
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

/// The decoder queries' constant half (normalised, projected, scaled), kept for the backward
/// through `A` and `c`.
struct QuerySide {
    query_norm: Norm,
    query: Lin,
    key: Lin,
    qhat: Vec<f32>,
    qrstd: Vec<f32>,
    qn: Vec<f32>,
    qp: Vec<f32>,
    att_scale: f32,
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

    /// The decoder's and the head's parameters in the loops' layouts, the queries folded into
    /// the keys (see the module docs).
    fn shared(
        &self,
        layer: &super::banded::QueryLayer,
        geometry: &Geometry,
        scale: f32,
    ) -> Result<(Shared, QuerySide)> {
        let d = self.embed.weight.dims()[1];
        let attn = &layer.attention;
        let heads = attn.heads;
        let dh = d / heads;
        let [g, _] = self.queries.dims();
        let q0 = values(self.queries.val(), "the decoder queries")?;
        let query_norm = Norm::read(&layer.norm, d, "the decoder norm")?;
        let query = Lin::read(&attn.query, "the decoder's query projection")?;
        let key = Lin::read(&attn.key, "the decoder's key projection")?;
        let lag_bias = values(attn.lag_bias.val(), "the decoder's lag bias")?;

        // The queries' constant half: normalised, projected, and folded into the keys.
        let (qhat, qrstd, qn) = query_norm.forward(&q0);
        let att_scale = 1.0 / (dh as f32).sqrt();
        let mut qp = query.forward(&qn);
        for x in qp.iter_mut() {
            *x *= att_scale;
        }
        let hg = heads * g;
        let (wk, bk) = (&key.w, &key.b);
        let mut a = vec![0f32; d * hg];
        let mut c = vec![0f32; hg];
        for h in 0..heads {
            for q in 0..g {
                let col = h * g + q;
                let qv = &qp[q * d + h * dh..][..dh];
                for i in 0..d {
                    let kr = &wk[i * d + h * dh..][..dh];
                    a[i * hg + col] = kr.iter().zip(qv).map(|(x, y)| x * y).sum();
                }
                c[col] = bk[h * dh..(h + 1) * dh]
                    .iter()
                    .zip(qv)
                    .map(|(x, y)| x * y)
                    .sum();
            }
        }
        let shared = Shared {
            d,
            heads,
            dh,
            queries: g,
            lags: attn.band + 1,
            pc: self.offsets_per_query * self.n_classes,
            window: geometry.window,
            classes: self.n_classes,
            mem_len: geometry.mem_len,
            steps: geometry.steps,
            scale,
            a_t: transpose(&a, d, hg),
            a,
            c,
            value: Lin::read(&attn.value, "the decoder's value projection")?,
            output: Lin::read(&attn.output, "the decoder's output projection")?,
            lag_bias,
            q0,
            head_norm: Norm::read(&self.head_norm, d, "the head norm")?,
            head: Lin::read(&self.head, "the head")?,
        };
        let side = QuerySide {
            query_norm,
            query,
            key,
            qhat,
            qrstd,
            qn,
            qp,
            att_scale,
        };
        Ok((shared, side))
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
        let (batch, steps, window, n0, mem_len) =
            (geo.batch, geo.steps, geo.window, geo.n0, geo.mem_len);
        if targets.len() != batch * steps * window {
            return Err(ModelError::Training(format!(
                "{} targets for a batch of {batch} × {steps} steps × {window} offsets",
                targets.len()
            )));
        }
        let count = targets.iter().filter(|&&y| y >= 0).count();
        let keep = (1.0 - self.dropout) as f32;
        let (shared, side) = self.shared(layer, &geo, 1.0 / keep)?;
        let (d, heads, dh, g) = (shared.d, shared.heads, shared.dh, shared.queries);

        // Dropout masks, in the burn path's order: the embedding, each encoder layer's
        // attention and feed-forward block (over that layer's input positions), the decoder's
        // attention, the head's norm.
        let layer_lens: Vec<usize> = encoder
            .bands()
            .scan(n0, |n, r| {
                let here = *n;
                *n -= r;
                Some(here)
            })
            .collect();
        let drawn = match rng {
            Some(rng) if self.dropout > 0.0 => {
                let embed = keep_flags(batch * n0 * d, keep, rng);
                let layers: Vec<(Vec<u8>, Vec<u8>)> = layer_lens
                    .iter()
                    .map(|&n| {
                        let a = keep_flags(batch * n * d, keep, rng);
                        (a, keep_flags(batch * n * d, keep, rng))
                    })
                    .collect();
                let a = keep_flags(batch * mem_len * g * d, keep, rng);
                let h = keep_flags(batch * steps * g * d, keep, rng);
                Some((embed, layers, a, h))
            }
            _ => None,
        };
        let (mask_a, mask_h) = match &drawn {
            Some((_, _, a, h)) => (Some(a.as_slice()), Some(h.as_slice())),
            None => (None, None),
        };
        let encoder_masks = |b: usize| encoder::Masks {
            embed: drawn
                .as_ref()
                .map(|(e, _, _, _)| &e[b * n0 * d..(b + 1) * n0 * d]),
            layers: layer_lens
                .iter()
                .enumerate()
                .map(|(l, &n)| match &drawn {
                    Some((_, layers, _, _)) => (
                        Some(&layers[l].0[b * n * d..(b + 1) * n * d]),
                        Some(&layers[l].1[b * n * d..(b + 1) * n * d]),
                    ),
                    None => (None, None),
                })
                .collect(),
            scale: 1.0 / keep,
        };

        let (wk, bk, qp) = (&side.key.w, &side.key.b, &side.qp);
        let hg = heads * g;

        // Every batch element on its own, threads over contiguous runs of them; their
        // gradients are added in batch order.
        let inv_count = if count == 0 { 0.0 } else { 1.0 / count as f32 };
        let (shared, encoder_ref) = (&shared, &encoder);
        let run = |b: usize| {
            dispatch(ElementOp {
                s: shared,
                encoder: encoder_ref,
                input: geo.input(b),
                encoder_masks: encoder_masks(b),
                targets: &targets[b * steps * window..(b + 1) * steps * window],
                mask_a: mask_a.map(|m| &m[b * mem_len * g * d..(b + 1) * mem_len * g * d]),
                mask_h: mask_h.map(|m| &m[b * steps * g * d..(b + 1) * steps * g * d]),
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

        // Back through A and c to W_k, b_k and the projected queries.
        let mut d_wk = vec![0f32; d * d];
        let mut d_bk = vec![0f32; d];
        let mut d_qp = vec![0f32; g * d];
        for h in 0..heads {
            for q in 0..g {
                let col = h * g + q;
                for k in 0..dh {
                    let j = h * dh + k;
                    let mut acc = total.d_c[col] * bk[j];
                    for i in 0..d {
                        let dai = total.d_a[i * hg + col];
                        d_wk[i * d + j] += dai * qp[q * d + j];
                        acc += dai * wk[i * d + j];
                    }
                    d_qp[q * d + j] = acc;
                    d_bk[j] += total.d_c[col] * qp[q * d + j];
                }
            }
        }
        // qp = (qn W_q + b_q) · scale.
        for x in d_qp.iter_mut() {
            *x *= side.att_scale;
        }
        let (d_wq, d_bq) = weight_grads(&side.qn, d, 0, &d_qp, d);
        let mut d_qn = vec![0f32; g * d];
        side.query.back(&d_qp, &mut d_qn, false);
        // The queries' norm, then the residual path.
        let (d_gamma_q, d_beta_q) = side.query_norm.backward(&mut d_qn, &side.qhat, &side.qrstd);
        let mut d_q = std::mem::take(&mut total.d_q0);
        for (x, y) in d_q.iter_mut().zip(&d_qn) {
            *x += y;
        }

        // The surrogate: every parameter times its gradient.
        let attn = &layer.attention;
        let mut terms = Vec::new();
        norm_terms(&mut terms, &layer.norm, d_gamma_q, d_beta_q);
        linear_terms(&mut terms, &attn.query, d_wq, d_bq);
        linear_terms(&mut terms, &attn.key, d_wk, d_bk);
        linear_terms(&mut terms, &attn.value, total.d_wv, total.d_bv);
        linear_terms(&mut terms, &attn.output, total.d_wo, total.d_bo);
        terms.push(term(attn.lag_bias.val(), total.d_bias));
        norm_terms(&mut terms, &self.head_norm, total.d_gamma_h, total.d_beta_h);
        linear_terms(&mut terms, &self.head, total.d_wh, total.d_bh);
        linear_terms(&mut terms, &self.embed, enc.embed.w, enc.embed.b);
        for (l, g) in self.encoder.iter().zip(enc.layers) {
            let a = &l.attention;
            norm_terms(
                &mut terms,
                &l.norm_attention,
                g.norm_attention.gamma,
                g.norm_attention.beta,
            );
            linear_terms(&mut terms, &a.query, g.query.w, g.query.b);
            linear_terms(&mut terms, &a.key, g.key.w, g.key.b);
            linear_terms(&mut terms, &a.value, g.value.w, g.value.b);
            linear_terms(&mut terms, &a.output, g.output.w, g.output.b);
            terms.push(term(a.lag_bias.val(), g.lag_bias));
            norm_terms(&mut terms, &l.norm_ff, g.norm_ff.gamma, g.norm_ff.beta);
            linear_terms(&mut terms, &l.ff.linear_inner, g.inner.w, g.inner.b);
            linear_terms(&mut terms, &l.ff.linear_outer, g.outer.w, g.outer.b);
        }
        norm_terms(
            &mut terms,
            &self.encoder_norm,
            enc.norm.gamma,
            enc.norm.beta,
        );
        let sur = term(self.queries.val(), d_q);
        Ok(FusedLoss {
            mean,
            surrogate: Some(terms.into_iter().fold(sur, |a, b| a + b)),
        })
    }
}

#[cfg(test)]
mod tests {
    use burn::module::{Module, ModuleVisitor, Param};
    use burn::tensor::Gradients;
    use rand::{Rng, SeedableRng};

    use super::*;
    use crate::loss::window_cross_entropy;
    use crate::transformer::testing::{small, values as read};
    use crate::transformer::{TransformerDesign, TransformerNet};

    /// Every float parameter's gradient, in the module's visiting order.
    struct Collect<'a> {
        grads: &'a Gradients,
        out: Vec<Vec<f32>>,
    }

    impl ModuleVisitor for Collect<'_> {
        fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
            self.out
                .push(p.val().grad(self.grads).map(read).unwrap_or_default());
        }
    }

    fn gradients(net: &BandedTransformer, grads: &Gradients) -> Vec<Vec<f32>> {
        let mut c = Collect {
            grads,
            out: Vec::new(),
        };
        net.visit(&mut c);
        c.out
    }

    fn banded(dropout: f64, decoder_layers: usize) -> BandedTransformer {
        let cfg = small(Some(TransformerDesign::Banded), 2)
            .with_decoder_layers(decoder_layers)
            .with_dropout(dropout);
        match cfg
            .init_seeded(&Device::flex().autodiff(), 1)
            .expect("valid")
        {
            TransformerNet::Banded(n) => n,
            TransformerNet::PerWindow(_) => panic!("asked for the banded design"),
        }
    }

    /// Inputs `[batch, 2, time]` and targets `[batch][time − skip][7]` (about a sixth missing).
    fn case(batch: usize, time: usize, skip: usize, seed: u64) -> (Tensor<3>, Vec<i8>) {
        let mut rng = ModelRng::seed_from_u64(seed);
        let x: Vec<f32> = (0..batch * 2 * time)
            .map(|_| rng.random_range(-1.5f32..1.5))
            .collect();
        let targets = (0..batch * (time - skip) * 7)
            .map(|_| rng.random_range(-1i8..5).min(2))
            .collect();
        let x = Tensor::<3>::from_data(
            TensorData::new(x, [batch, 2, time]),
            &Device::flex().autodiff(),
        );
        (x, targets)
    }

    fn rel_diff(a: &[f32], b: &[f32]) -> f32 {
        assert_eq!(a.len(), b.len());
        let scale = b.iter().fold(1e-3f32, |m, v| m.max(v.abs()));
        crate::testutil::max_diff(a, b) / scale
    }

    /// The fused decoder, head and loss give burn's loss and every parameter's gradient (the
    /// encoder's through the memory), with the same dropout masks from the same seed, for
    /// stretches with and without zeros in front, and draw exactly as many random numbers.
    #[test]
    fn the_fused_step_equals_burns_loss_and_gradients() {
        for (dropout, time, skip) in [(0.0, 30, 8), (0.3, 30, 8), (0.3, 25, 3), (0.2, 20, 0)] {
            let what = format!("dropout {dropout}, time {time}, skip {skip}");
            let net = banded(dropout, 1);
            assert!(net.fused_fits());
            let (x, targets) = case(3, time, skip, 11);

            let mut rng = ModelRng::seed_from_u64(5);
            let logits = net.forward_tail(x.clone(), skip, Some(&mut rng));
            let dims = logits.dims();
            let want = window_cross_entropy(&read(logits.clone()), &targets, 3, true);
            let g = Tensor::<4>::from_data(
                TensorData::new(want.grad.clone().expect("grad"), dims),
                &logits.device(),
            );
            let want_grads = gradients(&net, &(logits * g).sum().backward());
            let want_next: u64 = rng.random();

            let mut rng = ModelRng::seed_from_u64(5);
            let got = net
                .fused_loss(x, skip, &targets, Some(&mut rng))
                .expect("fused");
            assert!(
                (got.mean - want.mean()).abs() < 1e-5,
                "{what}: loss {} vs {}",
                got.mean,
                want.mean()
            );
            assert_eq!(
                rng.random::<u64>(),
                want_next,
                "{what}: random draws differ"
            );
            let sur = got.surrogate.expect("targets");
            let got_grads = gradients(&net, &sur.backward());
            assert_eq!(got_grads.len(), want_grads.len());
            for (i, (g, w)) in got_grads.iter().zip(&want_grads).enumerate() {
                assert!(
                    w.iter().any(|&v| v != 0.0),
                    "{what}: burn's gradient of parameter {i} is all zero"
                );
                let d = rel_diff(g, w);
                assert!(d < 1e-4, "{what}: parameter {i} off by {d} (relative)");
            }
        }
    }

    /// The fused forward gives burn's logits without dropout (the network's dropout set, and
    /// ignored), for stretches with and without zeros in front, and refuses a deeper decoder.
    #[test]
    fn the_fused_forward_equals_burns_logits() {
        for (dropout, batch, time, skip) in [(0.0, 3, 30, 8), (0.3, 2, 25, 3), (0.2, 5, 20, 0)] {
            let what = format!("dropout {dropout}, batch {batch}, time {time}, skip {skip}");
            let net = banded(dropout, 1);
            let (x, _) = case(batch, time, skip, 17);
            let want = read(net.forward_tail(x.clone(), skip, None));
            let got = net.fused_logits(x, skip).expect("fused");
            assert_eq!(got.len(), batch * (time - skip) * 7 * 3, "{what}");
            let d = rel_diff(&got, &want);
            assert!(d < 1e-5, "{what}: logits off by {d} (relative)");
        }
        let (x, _) = case(1, 20, 8, 3);
        let err = banded(0.1, 2).fused_logits(x, 8).expect_err("two layers");
        assert!(err.to_string().contains("one decoder layer"), "{err}");
    }

    /// Two decoder layers do not fit the fused step, and it says so instead of computing
    /// something else.
    #[test]
    fn a_deeper_decoder_is_refused() {
        let net = banded(0.1, 2);
        assert!(!net.fused_fits());
        let (x, targets) = case(1, 20, 8, 3);
        let err = net
            .fused_loss(x, 8, &targets, None)
            .err()
            .expect("two decoder layers");
        assert!(err.to_string().contains("one decoder layer"), "{err}");
    }

    /// Targets that do not match the batch are an error naming the shapes.
    #[test]
    fn mismatched_targets_are_an_error() {
        let net = banded(0.1, 1);
        let (x, targets) = case(2, 20, 8, 3);
        let err = net
            .fused_loss(x, 8, &targets[1..], None)
            .err()
            .expect("short targets");
        assert!(
            err.to_string().contains("targets for a batch of 2"),
            "{err}"
        );
    }
}
