//! The decoder layer and the head by hand, for one batch element: the learned queries folded
//! into the keys (a token's scores are `memory · A + c`), attention over each step's band, the
//! output projection, the head's norm, the head and the loss in place, and all of it backward;
//! then, once per batch, the query side's backward through `A` and `c`.

use super::Geometry;
use super::layers::{
    Lin, Norm, affine, attend, attend_backward, mask_at, product, transpose, values, weight_grads,
};
use crate::error::Result;
use crate::fast::gemm::{self, Dense};
use crate::transformer::banded::{BandedTransformer, QueryLayer};

/// What every batch element reads: sizes and the parameters in the layouts the loops want.
pub(super) struct Shared {
    pub(super) d: usize,
    pub(super) heads: usize,
    pub(super) dh: usize,
    pub(super) queries: usize,
    pub(super) lags: usize,
    /// Offsets × classes a query's head row holds.
    pub(super) pc: usize,
    pub(super) window: usize,
    pub(super) classes: usize,
    /// Memory positions and output steps per batch element; outputs are the last `steps`.
    pub(super) mem_len: usize,
    pub(super) steps: usize,
    /// Dropout's scale for kept values.
    pub(super) scale: f32,
    /// `[d][heads · queries]` and `[heads · queries]`: a token's scores per (head, query).
    pub(super) a: Vec<f32>,
    pub(super) a_t: Vec<f32>,
    pub(super) c: Vec<f32>,
    pub(super) value: Lin,
    pub(super) output: Lin,
    /// `[heads][queries][lags]`.
    pub(super) lag_bias: Vec<f32>,
    /// The learned queries `[queries][d]` (the residual stream before the layer).
    pub(super) q0: Vec<f32>,
    pub(super) head_norm: Norm,
    pub(super) head: Lin,
}

/// One batch element's loss sum and parameter gradients.
pub(super) struct Partial {
    pub(super) loss: f64,
    pub(super) d_a: Vec<f32>,
    pub(super) d_c: Vec<f32>,
    pub(super) d_wv: Vec<f32>,
    pub(super) d_bv: Vec<f32>,
    pub(super) d_wo: Vec<f32>,
    pub(super) d_bo: Vec<f32>,
    pub(super) d_bias: Vec<f32>,
    /// Residual-path gradient of the learned queries.
    pub(super) d_q0: Vec<f32>,
    pub(super) d_gamma_h: Vec<f32>,
    pub(super) d_beta_h: Vec<f32>,
    pub(super) d_wh: Vec<f32>,
    pub(super) d_bh: Vec<f32>,
}

impl Partial {
    pub(super) fn add(&mut self, o: &Partial) {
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

/// The decoder layer and the head forward for one batch element: `memory` `[mem_len][d]`,
/// the dropout masks of this element (`[mem_len][queries][d]` and `[steps][queries][d]`, none
/// at evaluation). What the backward reads, and the logits `[steps][queries][pc]` with the
/// head's bias (a step's first `window · classes` are its offsets × classes).
pub(super) struct Decoded {
    v: Vec<f32>,
    p: Vec<f32>,
    att: Vec<f32>,
    xhat: Vec<f32>,
    rstd: Vec<f32>,
    hd: Vec<f32>,
    pub(super) z: Vec<f32>,
}

#[inline(always)]
#[allow(clippy::needless_range_loop)]
pub(super) fn decode_forward(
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
pub(super) fn element(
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

/// The decoder queries' constant half (normalised, projected, scaled), kept for the backward
/// through `A` and `c`.
pub(super) struct QuerySide {
    pub(super) query_norm: Norm,
    pub(super) query: Lin,
    pub(super) key: Lin,
    pub(super) qhat: Vec<f32>,
    pub(super) qrstd: Vec<f32>,
    pub(super) qn: Vec<f32>,
    pub(super) qp: Vec<f32>,
    pub(super) att_scale: f32,
}

/// The gradients of the decoder's query side: the key projection's (through `A` and `c`),
/// the query projection's, the query norm's, and the learned queries' (both paths).
pub(super) struct QueryGrads {
    pub(super) d_wk: Vec<f32>,
    pub(super) d_bk: Vec<f32>,
    pub(super) d_wq: Vec<f32>,
    pub(super) d_bq: Vec<f32>,
    pub(super) d_gamma_q: Vec<f32>,
    pub(super) d_beta_q: Vec<f32>,
    pub(super) d_q: Vec<f32>,
}

impl QuerySide {
    /// Back from the batch's gradients of `A` and `c` (in `total`) to `W_k`, `b_k`, the query
    /// projection, its norm and the learned queries; takes the queries' residual-path gradient
    /// out of `total`.
    #[allow(clippy::needless_range_loop)]
    pub(super) fn backward(&self, s: &Shared, total: &mut Partial) -> QueryGrads {
        let (d, heads, dh, g) = (s.d, s.heads, s.dh, s.queries);
        let (wk, bk, qp) = (&self.key.w, &self.key.b, &self.qp);
        let hg = heads * g;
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
            *x *= self.att_scale;
        }
        let (d_wq, d_bq) = weight_grads(&self.qn, d, 0, &d_qp, d);
        let mut d_qn = vec![0f32; g * d];
        self.query.back(&d_qp, &mut d_qn, false);
        // The queries' norm, then the residual path.
        let (d_gamma_q, d_beta_q) = self.query_norm.backward(&mut d_qn, &self.qhat, &self.qrstd);
        let mut d_q = std::mem::take(&mut total.d_q0);
        for (x, y) in d_q.iter_mut().zip(&d_qn) {
            *x += y;
        }
        QueryGrads {
            d_wk,
            d_bk,
            d_wq,
            d_bq,
            d_gamma_q,
            d_beta_q,
            d_q,
        }
    }
}

impl BandedTransformer {
    /// The decoder's and the head's parameters in the loops' layouts, the queries folded into
    /// the keys (see the module docs).
    pub(super) fn shared(
        &self,
        layer: &QueryLayer,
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
}
