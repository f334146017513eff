//! The fused step's building blocks over plain buffers, each with its backward: products,
//! linear layers, layer norms, attention over one band, and dropout's keep flags.

use burn::prelude::*;
use rand::Rng;

use crate::error::{ModelError, Result};
use crate::fast::gemm::{self, Dense};
use crate::fast::kernels::col_sums;
use crate::init::ModelRng;

/// burn's `LayerNormConfig` default, which the banded design's norms are built with.
const LN_EPSILON: f32 = 1e-5;

pub(super) fn values<const D: usize>(t: Tensor<D>, what: &str) -> Result<Vec<f32>> {
    t.into_data()
        .try_to_vec::<f32>()
        .map_err(|e| ModelError::Training(format!("reading {what}: {e:?}")))
}

pub(super) fn optional<const D: usize>(
    p: Option<Tensor<D>>,
    len: usize,
    what: &str,
) -> Result<Vec<f32>> {
    match p {
        Some(t) => values(t, what),
        None => Ok(vec![0.0; len]),
    }
}

/// Keep flags of a dropout mask, drawn as [`crate::init::dropout_mask`] draws them.
pub(super) fn keep_flags(n: usize, keep: f32, rng: &mut ModelRng) -> Vec<u8> {
    (0..n)
        .map(|_| u8::from(rng.random::<f32>() < keep))
        .collect()
}

/// Mask value of flag `i` (1 without a mask).
#[inline(always)]
pub(super) fn mask_at(mask: Option<&[u8]>, i: usize, scale: f32) -> f32 {
    match mask {
        Some(m) => f32::from(m[i]) * scale,
        None => 1.0,
    }
}

/// `A·B` for A `[rows][k]`, B `[k][n]`.
pub(super) fn product(a: &[f32], k: usize, b: &[f32], n: usize) -> Vec<f32> {
    let mut c = vec![0f32; a.len() / k * n];
    gemm::rows_block(&mut c, n, 0, &Dense { a, k }, b, false);
    c
}

/// `A·B + bias` (the bias added to every row).
pub(super) fn affine(a: &[f32], k: usize, b: &[f32], bias: &[f32], n: usize) -> Vec<f32> {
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
pub(super) fn weight_grads(
    a: &[f32],
    k: usize,
    a0: usize,
    g: &[f32],
    n: usize,
) -> (Vec<f32>, Vec<f32>) {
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
pub(super) fn attend(pr: &mut [f32], v: &[f32], at: impl Fn(usize) -> usize, out: &mut [f32]) {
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
pub(super) fn attend_backward(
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
pub(super) fn transpose(m: &[f32], rows: usize, cols: usize) -> Vec<f32> {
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
    pub(super) w: Vec<f32>,
    pub(super) w_t: Vec<f32>,
    pub(super) b: Vec<f32>,
    pub(super) n_in: usize,
    pub(super) n_out: usize,
}

impl Lin {
    pub(super) fn read(l: &burn::nn::Linear, what: &str) -> Result<Lin> {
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

    pub(super) fn forward(&self, a: &[f32]) -> Vec<f32> {
        affine(a, self.n_in, &self.w, &self.b, self.n_out)
    }

    /// `g · Wᵀ` into `out` (`+=` with `accumulate`).
    pub(super) fn back(&self, g: &[f32], out: &mut [f32], accumulate: bool) {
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
    pub(super) gamma: Vec<f32>,
    pub(super) beta: Vec<f32>,
}

impl Norm {
    pub(super) fn read(n: &burn::nn::LayerNorm, d: usize, what: &str) -> Result<Norm> {
        Ok(Norm {
            gamma: values(n.gamma.val(), what)?,
            beta: optional(n.beta.as_ref().map(|b| b.val()), d, what)?,
        })
    }

    /// `(x̂, 1/σ, x̂·γ + β)` of every row.
    pub(super) fn forward(&self, x: &[f32]) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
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
    pub(super) fn backward(
        &self,
        dy: &mut [f32],
        xhat: &[f32],
        rstd: &[f32],
    ) -> (Vec<f32>, Vec<f32>) {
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
pub(super) fn norm_row(row: &[f32], out: &mut [f32]) -> (f32, f32) {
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
pub(super) fn norm_row_backward(dxhat: &mut [f32], xhat: &[f32], rstd: f32) {
    let d = dxhat.len() as f32;
    let m1 = dxhat.iter().sum::<f32>() / d;
    let m2 = dxhat.iter().zip(xhat).map(|(a, b)| a * b).sum::<f32>() / d;
    for (g, &x) in dxhat.iter_mut().zip(xhat) {
        *g = rstd * (*g - m1 - x * m2);
    }
}
