//! The fused forward pass: every residual block's two causal convolutions (their taps read
//! straight from the channels-last input), bias, ReLU and dropout in one pass, the residual;
//! and the inference logits for validation.

use std::time::{Duration, Instant};

use rand::RngCore;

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
        let mut drop_time = Duration::ZERO;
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
            // conv1: its taps read straight from the input (no im2col).
            let c1 = &spec.conv1;
            acts.h1.resize(rows * c1.c_out, 0.0);
            gemm::rows_product(
                &mut acts.h1,
                c1.c_out,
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
                false,
            );
            let td = Instant::now();
            bias_relu_dropout(
                &mut acts.h1,
                &self.slots[c1.b].value,
                size,
                time,
                drop,
                rng.as_deref_mut(),
                &mut self.words,
            );
            drop_time += td.elapsed();
            // conv2
            let c2 = &spec.conv2;
            acts.h2.resize(rows * c2.c_out, 0.0);
            gemm::rows_product(
                &mut acts.h2,
                c2.c_out,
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
                false,
            );
            let td = Instant::now();
            bias_relu_dropout(
                &mut acts.h2,
                &self.slots[c2.b].value,
                size,
                time,
                drop,
                rng.as_deref_mut(),
                &mut self.words,
            );
            drop_time += td.elapsed();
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
        self.timings.conv_forward += t0.elapsed().saturating_sub(drop_time);
        self.timings.dropout_bias_relu += drop_time;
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

/// `x + bias` per channel, ReLU, and the dropout mask drawn in burn's `[batch][channel][time]`
/// order, in place on channels-last rows `[batch][time][channel]`.
///
/// The mask's random words are drawn first, all at once (`next_u32`, the one word per value
/// that `random::<f32>()` takes, in `crate::init::dropout_mask`'s order; not `Rng::fill`,
/// whose byte conversion runs unoptimised in the dev profile), then applied by crops on every
/// thread.
fn bias_relu_dropout(
    x: &mut [f32],
    bias: &[f32],
    size: usize,
    time: usize,
    drop: Option<f64>,
    rng: Option<&mut ModelRng>,
    words: &mut Vec<u32>,
) {
    let c = bias.len();
    match (drop, rng) {
        (Some(p), Some(rng)) => {
            // The mask of `crate::init::dropout_mask`: keep when u < 1 − p, scaled by 1/(1 − p),
            // u = (word >> 8) · 2⁻²⁴ as rand's `StandardUniform` for f32 computes it.
            let keep = (1.0 - p) as f32;
            let scale = 1.0 / keep;
            let unit = 1.0 / ((1u32 << 24) as f32);
            words.clear();
            words.extend((0..size * c * time).map(|_| rng.next_u32()));
            let words = &words[..];
            par_units(x, time * c, |b0, part| {
                for (bl, block) in part.chunks_exact_mut(time * c).enumerate() {
                    let w = &words[(b0 + bl) * c * time..(b0 + bl + 1) * c * time];
                    for (t, row) in block.chunks_exact_mut(c).enumerate() {
                        for (ch, (v, &bc)) in row.iter_mut().zip(bias).enumerate() {
                            let u = unit * (w[ch * time + t] >> 8) as f32;
                            *v = if u < keep {
                                (*v + bc).max(0.0) * scale
                            } else {
                                0.0
                            };
                        }
                    }
                }
            });
        }
        _ => par_units(x, c, |_, part| {
            for row in part.chunks_exact_mut(c) {
                row.iter_mut()
                    .zip(bias)
                    .for_each(|(v, &b)| *v = (*v + b).max(0.0));
            }
        }),
    }
}
