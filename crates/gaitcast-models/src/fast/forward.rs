//! The fused forward pass: every residual block's two causal convolutions (their taps read
//! straight from the channels-last input), bias, ReLU and dropout in one pass, the residual;
//! and the inference logits for validation.

use std::time::Instant;

use rand::RngCore as _;

use super::kernels::par_units;
use super::{FastTcn, gemm};
use crate::init::ModelRng;

impl FastTcn {
    /// Forward pass of the blocks over a batch `[size][features][time]` (normalised inputs);
    /// the last block's output stays in `self.acts`. Dropout only with `rng`.
    pub(super) fn forward(
        &mut self,
        x: &[f32],
        size: usize,
        time: usize,
        mut rng: Option<&mut ModelRng>,
    ) {
        let t0 = Instant::now();
        self.refresh_weights();
        let features = self.blocks[0].conv1.c_in;
        assert_eq!(
            x.len(),
            size * features * time,
            "batch of [size][features][time]"
        );
        let rows = size * time;
        // [b][f][t] → [b][t][f].
        self.input.clear();
        self.input.resize(rows * features, 0.0);
        for b in 0..size {
            for f in 0..features {
                let src = &x[(b * features + f) * time..][..time];
                for (t, &v) in src.iter().enumerate() {
                    self.input[(b * time + t) * features + f] = v;
                }
            }
        }
        for i in 0..self.blocks.len() {
            let spec = self.blocks[i].clone();
            let x_in = if i == 0 {
                std::mem::take(&mut self.input)
            } else {
                std::mem::take(&mut self.acts[i - 1].out)
            };
            let mut acts = std::mem::take(&mut self.acts[i]);
            let weights = &self.weights[i];
            let drop = if rng.is_some() && spec.dropout > 0.0 {
                Some(spec.dropout)
            } else {
                None
            };
            acts.scale = drop.map_or(1.0, |p| 1.0 / (1.0 - p) as f32);
            // conv1 and conv2: their taps read straight from the input (no im2col), bias,
            // ReLU and dropout applied crop by crop while the crop's output is in L2.
            let c1 = &spec.conv1;
            acts.h1.resize(rows * c1.c_out, 0.0);
            conv_bias_relu_dropout(
                &mut acts.h1,
                &gemm::Taps {
                    x: &x_in,
                    c: c1.c_in,
                    time,
                    k: c1.k,
                    d: c1.d,
                    causal: true,
                    zeros: &self.zeros,
                },
                &weights.conv1.fwd,
                &self.slots[c1.b].value,
                time,
                drop,
                rng.as_deref_mut(),
            );
            let c2 = &spec.conv2;
            acts.h2.resize(rows * c2.c_out, 0.0);
            conv_bias_relu_dropout(
                &mut acts.h2,
                &gemm::Taps {
                    x: &acts.h1,
                    c: c2.c_in,
                    time,
                    k: c2.k,
                    d: c2.d,
                    causal: true,
                    zeros: &self.zeros,
                },
                &weights.conv2.fwd,
                &self.slots[c2.b].value,
                time,
                drop,
                rng.as_deref_mut(),
            );
            // residual and the ReLU after the sum
            let c_out = c2.c_out;
            acts.out.resize(rows * c_out, 0.0);
            let h2 = &acts.h2;
            match spec.down {
                Some((_, bi)) => {
                    gemm::rows_product(
                        &mut acts.out,
                        c_out,
                        &gemm::Dense {
                            a: &x_in,
                            k: c1.c_in,
                        },
                        &weights.down_fwd,
                        false,
                    );
                    let bd = &self.slots[bi].value;
                    par_units(&mut acts.out, c_out, |r0, part| {
                        let h = &h2[r0 * c_out..];
                        for (row, hr) in part.chunks_exact_mut(c_out).zip(h.chunks_exact(c_out)) {
                            for ((o, &b), &hv) in row.iter_mut().zip(bd).zip(hr) {
                                *o = (*o + b + hv).max(0.0);
                            }
                        }
                    });
                }
                None => {
                    let xr = &x_in;
                    par_units(&mut acts.out, 1, |i0, part| {
                        for ((o, &xv), &hv) in part.iter_mut().zip(&xr[i0..]).zip(&h2[i0..]) {
                            *o = (xv + hv).max(0.0);
                        }
                    });
                }
            }
            if i == 0 {
                self.input = x_in;
            } else {
                self.acts[i - 1].out = x_in;
            }
            self.acts[i] = acts;
        }
        self.timings.conv_forward += t0.elapsed();
    }

    /// Logits `[size][time − skip][head_out]` (bias included) without dropout: the network's
    /// inference forward (validation during training), equal to burn's within float rounding.
    pub fn logits(&mut self, x: &[f32], size: usize, time: usize, skip: usize) -> Vec<f32> {
        self.forward(x, size, time, None);
        let (c, hp, ho) = (self.head_in, self.head_pad, self.head_out);
        let last = &self.acts[self.blocks.len() - 1].out;
        let steps = time - skip;
        let mut hs = Vec::with_capacity(size * steps * c);
        for b in 0..size {
            hs.extend_from_slice(&last[(b * time + skip) * c..(b + 1) * time * c]);
        }
        let mut z = vec![0f32; size * steps * hp];
        gemm::rows_product(
            &mut z,
            hp,
            &gemm::Dense { a: &hs, k: c },
            &self.head_fwd,
            false,
        );
        let bias = &self.slots[self.head_b].value;
        let mut out = Vec::with_capacity(size * steps * ho);
        for row in z.chunks_exact(hp) {
            out.extend(row[..ho].iter().zip(bias).map(|(v, &b)| v + b));
        }
        out
    }
}

/// One causal convolution's output `y = taps · w` (`[size · time][c_out]`, channels last)
/// followed by `+ bias` per channel, ReLU and the dropout mask drawn in burn's
/// `[batch][channel][time]` order, crop by crop on every thread: each crop's product is
/// finished while its rows are still in L2.
///
/// The mask takes one word of the generator per value (`next_u32`, the word that
/// `random::<f32>()` takes, in `crate::init::dropout_mask`'s order). ChaCha is a counter-mode
/// stream, so each thread draws its own crops' words from a copy of the generator set to their
/// position in the stream (`set_word_pos`), and the caller's generator then skips the whole
/// layer's words: the same masks as one thread drawing them all in order.
#[allow(clippy::too_many_arguments)]
fn conv_bias_relu_dropout<S: gemm::RowSource>(
    y: &mut [f32],
    taps: &S,
    w: &[f32],
    bias: &[f32],
    time: usize,
    drop: Option<f64>,
    rng: Option<&mut ModelRng>,
) {
    let c = bias.len();
    let per_crop = c * time;
    let size = y.len() / per_crop;
    let mask = match (drop, rng) {
        (Some(p), Some(rng)) => {
            let base = rng.get_word_pos();
            let start = rng.clone();
            rng.set_word_pos(base + (size * per_crop) as u128);
            Some((keep_limit((1.0 - p) as f32), start, base))
        }
        _ => None,
    };
    // Fewer crops than threads (a validation batch of one long sequence): the product split
    // by rows first, then the element-wise pass.
    let by_crop = size >= super::kernels::threads();
    if !by_crop {
        gemm::rows_product(y, c, taps, w, false);
    }
    par_units(y, per_crop, |b0, part| {
        let mut words = mask.as_ref().map(|&((limit, scale), ref start, base)| {
            let mut local = start.clone();
            local.set_word_pos(base + (b0 * per_crop) as u128);
            (local, vec![0u32; per_crop], limit, scale)
        });
        for (bl, crop) in part.chunks_exact_mut(per_crop).enumerate() {
            if by_crop {
                gemm::rows_block(crop, c, (b0 + bl) * time, taps, w, false);
            }
            match &mut words {
                Some((local, buf, limit, scale)) => {
                    let (limit, scale) = (*limit, *scale);
                    buf.iter_mut().for_each(|v| *v = local.next_u32());
                    for (t, row) in crop.chunks_exact_mut(c).enumerate() {
                        for (ch, (v, &bc)) in row.iter_mut().zip(bias).enumerate() {
                            *v = if buf[ch * time + t] <= limit {
                                (*v + bc).max(0.0) * scale
                            } else {
                                0.0
                            };
                        }
                    }
                }
                None => {
                    for row in crop.chunks_exact_mut(c) {
                        row.iter_mut()
                            .zip(bias)
                            .for_each(|(v, &b)| *v = (*v + b).max(0.0));
                    }
                }
            }
        }
    });
}

/// The dropout mask of `crate::init::dropout_mask` on the words themselves: it keeps a value
/// when `u < keep`, `u = (word >> 8) · 2⁻²⁴` (rand's `StandardUniform` for f32), and scales it
/// by `1 / keep`. `u` is exact in f32, so `u < keep` ⇔ `word >> 8 < ⌈keep · 2²⁴⌉` ⇔
/// `word ≤ ⌈keep · 2²⁴⌉ · 2⁸ − 1`: one integer comparison per value. Returns that limit and the
/// scale.
fn keep_limit(keep: f32) -> (u32, f32) {
    assert!(
        keep > 0.0 && keep <= 1.0,
        "keep probability {keep} out of (0, 1]"
    );
    let bound = (f64::from(keep) * f64::from(1u32 << 24)).ceil() as u64;
    let limit = u32::try_from((bound << 8) - 1).expect("at most 2^32 - 1");
    (limit, 1.0 / keep)
}

#[cfg(test)]
mod mask_tests {
    use super::keep_limit;

    /// The integer limit keeps exactly the words whose `u` rand's f32 draw keeps, at the
    /// edges of the comparison and for keep probabilities down to tiny and up to 1.
    #[test]
    fn the_integer_limit_keeps_what_the_float_comparison_keeps() {
        let unit = 1.0 / ((1u32 << 24) as f32);
        for keep in [
            0.9f32,
            0.8,
            0.5,
            0.1,
            1e-7,
            1.0 - 1.0 / 16_777_216.0,
            1.0,
            0.3333333,
        ] {
            let (limit, _) = keep_limit(keep);
            let edge = (limit >> 8) as u64;
            for m in [
                0u64,
                1,
                edge.saturating_sub(1),
                edge,
                edge + 1,
                (1 << 24) - 1,
            ] {
                let m = m.min((1 << 24) - 1) as u32;
                for low in [0u32, 255] {
                    let word = (m << 8) | low;
                    let float = (unit * (word >> 8) as f32) < keep;
                    assert_eq!(word <= limit, float, "keep {keep}, word {word:#x}");
                }
            }
        }
    }
}
