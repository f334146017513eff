//! The fused backward pass through the blocks: through the ReLUs and dropout masks, each
//! convolution's weight gradient crop by crop and its input gradient through the adjoint taps,
//! the residual path, and the weight normalisation's backward.

use std::time::Instant;

use super::kernels::{crops_then_col_sums, par_units};
use super::layout::transpose_into;
use super::{ConvSpec, FastTcn, Slot, gemm};

impl FastTcn {
    /// Backward through the blocks from the gradient at the last block's output in
    /// `self.grads.out`.
    pub(super) fn backward(&mut self, size: usize, time: usize) {
        let t0 = Instant::now();
        let rows = size * time;
        let mut g = std::mem::take(&mut self.grads);
        for i in (0..self.blocks.len()).rev() {
            let spec = self.blocks[i].clone();
            let (c1, c2) = (&spec.conv1, &spec.conv2);
            let c_out = c2.c_out;
            let acts = &self.acts[i];
            let x_in: &[f32] = if i == 0 {
                &self.input
            } else {
                &self.acts[i - 1].out
            };
            let w = &self.weights[i];
            let zeros = &self.zeros;
            // Through the ReLU after the sum (with the residual's bias gradient, its column
            // sums, when the block has a 1×1 convolution there).
            let out = &acts.out;
            let crop = time * c_out;
            let down_bias = spec.down.map(|(_, bi)| bi);
            crops_then_col_sums(
                &mut g.out,
                crop,
                c_out,
                down_bias.map(|bi| self.slots[bi].grad.as_mut_slice()),
                |b, part| {
                    for (gv, &o) in part.iter_mut().zip(&out[b * crop..]) {
                        if o <= 0.0 {
                            *gv = 0.0;
                        }
                    }
                },
            );
            // conv2: through dropout and ReLU (and its bias gradient); weight gradient from
            // its input's taps, input gradient through the adjoint taps (a transposed
            // convolution, no col2im).
            let bias = &mut self.slots[c2.b].grad;
            masked_into(&g.out, &acts.h2, acts.scale, &mut g.a2, time, bias);
            g.wt.resize(c2.k * c2.c_in * c_out, 0.0);
            gemm::conv_weight_grad(&mut g.wt, &acts.h1, c2.c_in, &g.a2, c_out, time, c2.k, c2.d);
            weight_grad(&mut self.slots, c2, &g.wt);
            g.h1.resize(rows * c2.c_in, 0.0);
            let adjoint = gemm::Taps {
                x: &g.a2,
                c: c_out,
                time,
                k: c2.k,
                d: c2.d,
                causal: false,
                zeros,
            };
            gemm::rows_product(&mut g.h1, c2.c_in, &adjoint, &w.conv2.bwd, false);
            // conv1
            let bias = &mut self.slots[c1.b].grad;
            masked_into(&g.h1, &acts.h1, acts.scale, &mut g.a1, time, bias);
            g.wt.resize(c1.k * c1.c_in * c1.c_out, 0.0);
            gemm::conv_weight_grad(&mut g.wt, x_in, c1.c_in, &g.a1, c1.c_out, time, c1.k, c1.d);
            weight_grad(&mut self.slots, c1, &g.wt);
            if i > 0 {
                g.x.resize(rows * c1.c_in, 0.0);
                let adjoint = gemm::Taps {
                    x: &g.a1,
                    c: c1.c_out,
                    time,
                    k: c1.k,
                    d: c1.d,
                    causal: false,
                    zeros,
                };
                gemm::rows_product(&mut g.x, c1.c_in, &adjoint, &w.conv1.bwd, false);
            }
            // The residual path.
            match spec.down {
                Some((wi, _)) => {
                    let c_in = c1.c_in;
                    g.wt.resize(c_in * c_out, 0.0);
                    gemm::conv_weight_grad(&mut g.wt, x_in, c_in, &g.out, c_out, time, 1, 1);
                    transpose_into(&g.wt, c_in, c_out, &mut self.slots[wi].grad);
                    if i > 0 {
                        let dense = gemm::Dense {
                            a: &g.out,
                            k: c_out,
                        };
                        gemm::rows_product(&mut g.x, c_in, &dense, &self.slots[wi].value, true);
                    }
                }
                None => {
                    if i > 0 {
                        let go = &g.out;
                        par_units(&mut g.x, 1, |i0, part| {
                            for (a, &b) in part.iter_mut().zip(&go[i0..]) {
                                *a += b;
                            }
                        });
                    }
                }
            }
            // The gradient at this block's input is the previous block's output gradient.
            std::mem::swap(&mut g.out, &mut g.x);
        }
        self.grads = g;
        self.timings.conv_backward += t0.elapsed();
    }
}

/// The gradient through `h = relu(a) · mask` into `out`: `g · scale` where `h > 0`, else 0;
/// and its column sums (the bias's gradient, `bias.len()` columns) into `bias`, crop by crop
/// of `time` rows in the same pass.
fn masked_into(
    g: &[f32],
    h: &[f32],
    scale: f32,
    out: &mut Vec<f32>,
    time: usize,
    bias: &mut [f32],
) {
    out.resize(g.len(), 0.0);
    let crop = time * bias.len();
    crops_then_col_sums(out, crop, bias.len(), Some(bias), |b, part| {
        let (g, h) = (&g[b * crop..], &h[b * crop..]);
        for ((o, &gv), &hv) in part.iter_mut().zip(g).zip(h) {
            *o = if hv > 0.0 { gv * scale } else { 0.0 };
        }
    });
}

/// Stores the gradient of a convolution's parameters from that of its effective weight,
/// given in the forward layout `[k·c_in][c_out]` (through the weight normalisation when there
/// is one).
fn weight_grad(slots: &mut [Slot], spec: &ConvSpec, g_fwd: &[f32]) {
    let row = spec.k * spec.c_in;
    // [k·c_in][c_out] → [c_out][k·c_in], the slot layout.
    let mut g_eff = std::mem::take(&mut slots[spec.w].grad);
    transpose_into(g_fwd, row, spec.c_out, &mut g_eff);
    match spec.g {
        None => slots[spec.w].grad = g_eff,
        Some(gi) => {
            // w = g·v/n: dg = (dw·v)/n, dv = (g/n)·(dw − (dw·v)/n²·v).
            let mut gv = vec![0f32; g_eff.len()];
            let mut gg = vec![0f32; spec.c_out];
            for o in 0..spec.c_out {
                let v = &slots[spec.w].value[o * row..(o + 1) * row];
                let dw = &g_eff[o * row..(o + 1) * row];
                let g = slots[gi].value[o];
                let n2: f32 = v.iter().map(|&x| x * x).sum();
                let n = n2.sqrt();
                let dot: f32 = dw.iter().zip(v).map(|(a, b)| a * b).sum();
                gg[o] = dot / n;
                for ((out, &d), &x) in gv[o * row..(o + 1) * row].iter_mut().zip(dw).zip(v) {
                    *out = g / n * (d - dot / n2 * x);
                }
            }
            slots[spec.w].grad = gv;
            slots[gi].grad = gg;
        }
    }
}
