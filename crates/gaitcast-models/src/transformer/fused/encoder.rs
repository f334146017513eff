//! The banded encoder by hand: the token embedding, every pre-norm layer (banded causal
//! self-attention with its lag bias, the GELU feed-forward block, dropout after each) and the
//! final norm, forward and backward for one batch element.
//!
//! A layer of band `r` reads `n` positions and writes the `n − r` whose band lies wholly
//! inside its input (the burn path computes the first `r` too, from zero keys and values in
//! front, and drops them before the next stage: nothing downstream reads them). Position `j`
//! of a layer's output is position `j + r` of its input.

use super::layers::{Lin, Norm, attend, attend_backward, mask_at, values, weight_grads};
use crate::error::Result;
use crate::transformer::banded::{BandedLayer, BandedTransformer};

/// `1/√2` and `1/√(2π)`, as burn-flex's GELU and its backward write them.
const SQRT_2: f32 = core::f32::consts::SQRT_2;

/// `Φ(x)`, the normal CDF GELU multiplies by (`gelu(x) = x · Φ(x)`), as burn-flex computes it.
#[inline(always)]
fn normal_cdf(x: f32) -> f32 {
    0.5 * (1.0 + libm::erff(x / SQRT_2))
}

/// GELU's derivative from `Φ(x)` kept from the forward: `Φ(x) + x · φ(x)`.
#[inline(always)]
fn gelu_grad(x: f32, cdf: f32) -> f32 {
    let inv_sqrt_2pi: f32 = 1.0 / (2.0 * core::f32::consts::PI).sqrt();
    cdf + x * inv_sqrt_2pi * (-0.5 * x * x).exp()
}

/// One encoder layer's parameters.
pub(super) struct Layer {
    norm_attention: Norm,
    query: Lin,
    key: Lin,
    value: Lin,
    output: Lin,
    /// `[heads][band + 1]`.
    lag_bias: Vec<f32>,
    band: usize,
    norm_ff: Norm,
    inner: Lin,
    outer: Lin,
}

/// The encoder's parameters.
pub(super) struct Encoder {
    embed: Lin,
    layers: Vec<Layer>,
    norm: Norm,
    heads: usize,
    d: usize,
}

impl Encoder {
    pub(super) fn read(net: &BandedTransformer) -> Result<Encoder> {
        let d = net.embed.weight.dims()[1];
        let layer = |l: &BandedLayer| -> Result<Layer> {
            let a = &l.attention;
            Ok(Layer {
                norm_attention: Norm::read(&l.norm_attention, d, "an encoder norm")?,
                query: Lin::read(&a.query, "an encoder query projection")?,
                key: Lin::read(&a.key, "an encoder key projection")?,
                value: Lin::read(&a.value, "an encoder value projection")?,
                output: Lin::read(&a.output, "an encoder output projection")?,
                lag_bias: values(a.lag_bias.val(), "an encoder lag bias")?,
                band: a.band,
                norm_ff: Norm::read(&l.norm_ff, d, "an encoder norm")?,
                inner: Lin::read(&l.ff.linear_inner, "a feed-forward layer")?,
                outer: Lin::read(&l.ff.linear_outer, "a feed-forward layer")?,
            })
        };
        Ok(Encoder {
            embed: Lin::read(&net.embed, "the embedding")?,
            layers: net.encoder.iter().map(layer).collect::<Result<_>>()?,
            norm: Norm::read(&net.encoder_norm, d, "the encoder norm")?,
            heads: net.encoder.first().map_or(1, |l| l.attention.heads),
            d,
        })
    }

    /// Total band of the layers (positions the encoder consumes).
    pub(super) fn reach(&self) -> usize {
        self.bands().sum()
    }

    /// Each layer's band, first layer first.
    pub(super) fn bands(&self) -> impl Iterator<Item = usize> + '_ {
        self.layers.iter().map(|l| l.band)
    }
}

/// A linear layer's gradients.
pub(super) struct LinGrad {
    pub w: Vec<f32>,
    pub b: Vec<f32>,
}

pub(super) struct NormGrad {
    pub gamma: Vec<f32>,
    pub beta: Vec<f32>,
}

pub(super) struct LayerGrad {
    pub norm_attention: NormGrad,
    pub query: LinGrad,
    pub key: LinGrad,
    pub value: LinGrad,
    pub output: LinGrad,
    pub lag_bias: Vec<f32>,
    pub norm_ff: NormGrad,
    pub inner: LinGrad,
    pub outer: LinGrad,
}

/// The encoder's gradients for one batch element (or summed over several).
pub(super) struct EncoderGrad {
    pub embed: LinGrad,
    pub layers: Vec<LayerGrad>,
    pub norm: NormGrad,
}

fn add(a: &mut [f32], b: &[f32]) {
    for (x, y) in a.iter_mut().zip(b) {
        *x += y;
    }
}

impl LinGrad {
    fn add(&mut self, o: &LinGrad) {
        add(&mut self.w, &o.w);
        add(&mut self.b, &o.b);
    }
}

impl NormGrad {
    fn add(&mut self, o: &NormGrad) {
        add(&mut self.gamma, &o.gamma);
        add(&mut self.beta, &o.beta);
    }
}

impl EncoderGrad {
    pub(super) fn add(&mut self, o: &EncoderGrad) {
        self.embed.add(&o.embed);
        self.norm.add(&o.norm);
        for (a, b) in self.layers.iter_mut().zip(&o.layers) {
            a.norm_attention.add(&b.norm_attention);
            a.query.add(&b.query);
            a.key.add(&b.key);
            a.value.add(&b.value);
            a.output.add(&b.output);
            add(&mut a.lag_bias, &b.lag_bias);
            a.norm_ff.add(&b.norm_ff);
            a.inner.add(&b.inner);
            a.outer.add(&b.outer);
        }
    }
}

/// What a layer's backward needs of its forward.
struct LayerCache {
    n_in: usize,
    xhat1: Vec<f32>,
    rstd1: Vec<f32>,
    /// The normed input (keys', values' and queries' input), `[n_in][d]`.
    y: Vec<f32>,
    /// Queries of the output positions `[n_out][d]`, keys and values `[n_in][d]`.
    q: Vec<f32>,
    k: Vec<f32>,
    v: Vec<f32>,
    /// `[n_out][heads][band + 1]`.
    p: Vec<f32>,
    att: Vec<f32>,
    xhat2: Vec<f32>,
    rstd2: Vec<f32>,
    z: Vec<f32>,
    u: Vec<f32>,
    /// `Φ(u)` (the backward reuses it) and `gelu(u) = u · Φ(u)`.
    cdf: Vec<f32>,
    gu: Vec<f32>,
}

/// The encoder's forward state for one batch element.
pub(super) struct Cache {
    /// Channels-last input `[n0][features]`.
    input: Vec<f32>,
    layers: Vec<LayerCache>,
    xhat: Vec<f32>,
    rstd: Vec<f32>,
}

/// One dropout mask's keep flags (`None`: no dropout).
pub(super) type Mask<'a> = Option<&'a [u8]>;

/// Dropout masks of one batch element: the embedding's `[n0][d]`, then per layer the
/// attention's and the feed-forward block's `[n_in][d]`.
pub(super) struct Masks<'a> {
    pub embed: Mask<'a>,
    pub layers: Vec<(Mask<'a>, Mask<'a>)>,
    pub scale: f32,
}

impl Encoder {
    /// The memory `[n0 − reach][d]` of `input` (`[n0][features]`, channels-last) and what the
    /// backward needs.
    #[inline(always)]
    pub(super) fn forward(&self, input: Vec<f32>, masks: &Masks<'_>) -> (Vec<f32>, Cache) {
        let (d, heads) = (self.d, self.heads);
        let dh = d / heads;
        let scale = 1.0 / (dh as f32).sqrt();
        let mut x = self.embed.forward(&input);
        for (i, v) in x.iter_mut().enumerate() {
            *v *= mask_at(masks.embed, i, masks.scale);
        }
        let mut caches = Vec::with_capacity(self.layers.len());
        for (layer, &(mask_a, mask_f)) in self.layers.iter().zip(&masks.layers) {
            let n_in = x.len() / d;
            let r = layer.band;
            let lags = r + 1;
            let n_out = n_in - r;
            let (xhat1, rstd1, y) = layer.norm_attention.forward(&x);
            let q = layer.query.forward(&y[r * d..]);
            let k = layer.key.forward(&y);
            let v = layer.value.forward(&y);
            let mut p = vec![0f32; n_out * heads * lags];
            let mut att = vec![0f32; n_out * d];
            for j in 0..n_out {
                let pos = j + r;
                for h in 0..heads {
                    let qv = &q[j * d + h * dh..][..dh];
                    let bias = &layer.lag_bias[h * lags..(h + 1) * lags];
                    let pr = &mut p[(j * heads + h) * lags..][..lags];
                    for l in 0..lags {
                        let kv = &k[(pos - l) * d + h * dh..][..dh];
                        let dot: f32 = qv.iter().zip(kv).map(|(a, b)| a * b).sum();
                        pr[l] = dot * scale + bias[l];
                    }
                    let out = &mut att[j * d + h * dh..][..dh];
                    attend(pr, &v, |l| (pos - l) * d + h * dh, out);
                }
            }
            let a = layer.output.forward(&att);
            let mut xm = vec![0f32; n_out * d];
            for j in 0..n_out {
                let pos = j + r;
                for c in 0..d {
                    let m = mask_at(mask_a, pos * d + c, masks.scale);
                    xm[j * d + c] = x[pos * d + c] + a[j * d + c] * m;
                }
            }
            let (xhat2, rstd2, z) = layer.norm_ff.forward(&xm);
            let u = layer.inner.forward(&z);
            let cdf: Vec<f32> = u.iter().map(|&v| normal_cdf(v)).collect();
            let gu: Vec<f32> = u
                .iter()
                .zip(&cdf)
                .map(|(&v, &c)| 0.5 * v * (2.0 * c))
                .collect();
            let f = layer.outer.forward(&gu);
            for j in 0..n_out {
                let pos = j + r;
                for c in 0..d {
                    let m = mask_at(mask_f, pos * d + c, masks.scale);
                    xm[j * d + c] += f[j * d + c] * m;
                }
            }
            caches.push(LayerCache {
                n_in,
                xhat1,
                rstd1,
                y,
                q,
                k,
                v,
                p,
                att,
                xhat2,
                rstd2,
                z,
                u,
                cdf,
                gu,
            });
            x = xm;
        }
        let (xhat, rstd, memory) = self.norm.forward(&x);
        (
            memory,
            Cache {
                input,
                layers: caches,
                xhat,
                rstd,
            },
        )
    }

    /// Back from `∂L/∂memory` to every parameter of the encoder.
    #[inline(always)]
    pub(super) fn backward(
        &self,
        cache: &Cache,
        mut d_x: Vec<f32>,
        masks: &Masks<'_>,
    ) -> EncoderGrad {
        let (d, heads) = (self.d, self.heads);
        let dh = d / heads;
        let scale = 1.0 / (dh as f32).sqrt();
        let (dg, db) = self.norm.backward(&mut d_x, &cache.xhat, &cache.rstd);
        let norm = NormGrad {
            gamma: dg,
            beta: db,
        };
        let mut grads = Vec::with_capacity(self.layers.len());
        for ((layer, c), &(mask_a, mask_f)) in self
            .layers
            .iter()
            .zip(&cache.layers)
            .zip(&masks.layers)
            .rev()
        {
            let r = layer.band;
            let lags = r + 1;
            let n_in = c.n_in;
            let n_out = n_in - r;
            // d_x is ∂L/∂(layer output) `[n_out][d]`: the feed-forward branch first.
            let mut df = vec![0f32; n_out * d];
            for j in 0..n_out {
                let pos = j + r;
                for k in 0..d {
                    df[j * d + k] = d_x[j * d + k] * mask_at(mask_f, pos * d + k, masks.scale);
                }
            }
            let (w2, b2) = weight_grads(&c.gu, layer.outer.n_in, 0, &df, d);
            let mut du = vec![0f32; c.u.len()];
            layer.outer.back(&df, &mut du, false);
            for ((g, &u), &cdf) in du.iter_mut().zip(&c.u).zip(&c.cdf) {
                *g *= gelu_grad(u, cdf);
            }
            let (w1, b1) = weight_grads(&c.z, d, 0, &du, layer.inner.n_out);
            let mut dz = vec![0f32; n_out * d];
            layer.inner.back(&du, &mut dz, false);
            let (g2, be2) = layer.norm_ff.backward(&mut dz, &c.xhat2, &c.rstd2);
            // ∂L/∂x_mid = the residual plus the norm's input gradient.
            let mut dxm = d_x;
            add(&mut dxm, &dz);
            // The attention branch.
            let mut da = vec![0f32; n_out * d];
            for j in 0..n_out {
                let pos = j + r;
                for k in 0..d {
                    da[j * d + k] = dxm[j * d + k] * mask_at(mask_a, pos * d + k, masks.scale);
                }
            }
            let (wo, bo) = weight_grads(&c.att, d, 0, &da, d);
            let mut datt = vec![0f32; n_out * d];
            layer.output.back(&da, &mut datt, false);
            let mut dq = vec![0f32; n_out * d];
            let mut dk = vec![0f32; n_in * d];
            let mut dv = vec![0f32; n_in * d];
            let mut d_bias = vec![0f32; heads * lags];
            let mut ds_band = vec![0f32; lags];
            for j in 0..n_out {
                let pos = j + r;
                for h in 0..heads {
                    let pr = &c.p[(j * heads + h) * lags..][..lags];
                    let dat = &datt[j * d + h * dh..][..dh];
                    let at = |l| (pos - l) * d + h * dh;
                    attend_backward(pr, dat, &c.v, at, &mut dv, &mut ds_band);
                    let qv = &c.q[j * d + h * dh..][..dh];
                    let bias = &mut d_bias[h * lags..(h + 1) * lags];
                    for l in 0..lags {
                        let ds = ds_band[l];
                        bias[l] += ds;
                        let at = (pos - l) * d + h * dh;
                        let dss = ds * scale;
                        let dqr = &mut dq[j * d + h * dh..][..dh];
                        for (g, &kx) in dqr.iter_mut().zip(&c.k[at..at + dh]) {
                            *g += dss * kx;
                        }
                        for (g, &qx) in dk[at..at + dh].iter_mut().zip(qv) {
                            *g += dss * qx;
                        }
                    }
                }
            }
            let (wq, bq) = weight_grads(&c.y, d, r, &dq, d);
            let (wk, bk) = weight_grads(&c.y, d, 0, &dk, d);
            let (wv, bv) = weight_grads(&c.y, d, 0, &dv, d);
            let mut dy = vec![0f32; n_in * d];
            layer.key.back(&dk, &mut dy, false);
            layer.value.back(&dv, &mut dy, true);
            layer.query.back(&dq, &mut dy[r * d..], true);
            let (g1, be1) = layer.norm_attention.backward(&mut dy, &c.xhat1, &c.rstd1);
            // ∂L/∂(layer input): the norm's path everywhere, the residual at the outputs.
            for j in 0..n_out {
                let pos = j + r;
                for k in 0..d {
                    dy[pos * d + k] += dxm[j * d + k];
                }
            }
            d_x = dy;
            grads.push(LayerGrad {
                norm_attention: NormGrad {
                    gamma: g1,
                    beta: be1,
                },
                query: LinGrad { w: wq, b: bq },
                key: LinGrad { w: wk, b: bk },
                value: LinGrad { w: wv, b: bv },
                output: LinGrad { w: wo, b: bo },
                lag_bias: d_bias,
                norm_ff: NormGrad {
                    gamma: g2,
                    beta: be2,
                },
                inner: LinGrad { w: w1, b: b1 },
                outer: LinGrad { w: w2, b: b2 },
            });
        }
        grads.reverse();
        // The embedding, through its dropout.
        for (i, g) in d_x.iter_mut().enumerate() {
            *g *= mask_at(masks.embed, i, masks.scale);
        }
        let (we, be) = weight_grads(&cache.input, self.embed.n_in, 0, &d_x, d);
        EncoderGrad {
            embed: LinGrad { w: we, b: be },
            layers: grads,
            norm,
        }
    }
}
