//! The fused TCN training step: forward, target-window loss, backward and AdamW of the
//! [`Tcn`] written out over plain buffers that live across steps.
//!
//! burn's autodiff path (`TrainKernel::Burn`) records every tensor operation of a step,
//! materialises the `[batch, steps, 2N+1, classes]` logits and their gradient as separate
//! tensors, allocates every intermediate afresh and runs AdamW as a dozen tensor operations per
//! parameter. This path computes the same step by hand:
//!
//! - each dilated causal convolution is one register-blocked product whose A rows are the
//!   taps read straight from the channels-last input ([`gemm::Taps`], no im2col); its
//!   backward is the weight gradient summed crop by crop ([`gemm::conv_weight_grad`]) and the
//!   input gradient as the adjoint taps (a transposed convolution, no col2im); bias, ReLU and
//!   the dropout mask are one pass;
//! - the head runs tile by tile, 64 scored steps of one crop at a time: the tile's logits,
//!   the loss *in place* (the logits become their gradient, the head's bias added and its
//!   gradient summed in the same pass, [`kernels::loss_block`]), then the tile's input
//!   gradient and its share of the head's weight gradient, so the `[batch · steps, 363]`
//!   logits never exist whole and stay in L2;
//! - weight normalisation and its backward, per-parameter gradient clipping and AdamW run on
//!   flat buffers with burn's formulas (`burn-optim`'s `AdamW`, `GradientClippingConfig::Norm`);
//! - the products ([`gemm`]) write into buffers kept across steps, use AVX2+FMA through
//!   `pulp`'s runtime dispatch in safe code, and sum every output in a fixed order, so the
//!   result does not depend on the number of threads.
//!
//! It draws the dropout masks from the caller's generator in exactly the order and element
//! order of [`crate::tcn::TemporalBlock::forward`] (`[batch][channel][time]`), so a seed gives
//! the same masks, crops and shuffles on either path; the weights then differ only by float
//! rounding (the products sum in a different order). The trained weights go back into the
//! caller's burn [`Tcn`] (same parameter ids, same record), so saving, streaming and bundles
//! see a `Tcn` like any other.

pub(crate) mod gemm;
pub(crate) mod kernels;
mod profile;

pub use profile::profile_steps;

/// What the fused step's products and loss run on here: AVX2+FMA when the CPU has them
/// (detected at run time), else plain arithmetic.
pub fn kernel_lanes() -> &'static str {
    if crate::simd::vectorised() {
        "AVX2+FMA"
    } else {
        "plain (no AVX2+FMA)"
    }
}

#[cfg(test)]
mod tests;

use std::time::{Duration, Instant};

use burn::prelude::*;
use rand::RngCore;

use crate::batch::Batch;
use crate::init::ModelRng;
use crate::tcn::{CausalConv, Tcn};
use kernels::{col_sums, par_units};

/// AdamW's settings, as burn's `AdamWConfig` has them (β₁ 0.9, β₂ 0.999, ε 1e-5).
#[derive(Debug, Clone, Copy)]
pub(crate) struct AdamW {
    pub beta_1: f32,
    pub beta_2: f32,
    pub epsilon: f32,
    pub weight_decay: f32,
    /// Clip each parameter's gradient to this L2 norm.
    pub clip_norm: Option<f32>,
}

impl AdamW {
    /// burn's defaults with `weight_decay` and optional per-parameter norm clipping.
    pub fn new(weight_decay: f32, clip_norm: Option<f32>) -> Self {
        Self {
            beta_1: 0.9,
            beta_2: 0.999,
            epsilon: 1e-5,
            weight_decay,
            clip_norm,
        }
    }
}

/// Where a step's time went, summed over steps.
#[derive(Debug, Clone, Copy, Default)]
pub struct StepTimings {
    pub steps: usize,
    /// Input transpose, convolution products, residuals (forward).
    pub conv_forward: Duration,
    /// Bias, ReLU and dropout masks of the convolutions (forward).
    pub dropout_bias_relu: Duration,
    /// The head fused with the loss, tile by tile: its product, softmax, cross-entropy and
    /// gradient, the bias gradient, and its two gradient products.
    pub head_and_loss: Duration,
    /// The convolutions' backward (products, masks).
    pub conv_backward: Duration,
    /// Weight norm backward, clipping and AdamW.
    pub optimizer: Duration,
}

impl StepTimings {
    /// `(label, milliseconds per step)` of each part.
    pub fn per_step_ms(&self) -> Vec<(&'static str, f64)> {
        let n = self.steps.max(1) as f64;
        let ms = |d: Duration| d.as_secs_f64() * 1e3 / n;
        vec![
            ("conv forward", ms(self.conv_forward)),
            ("bias+relu+dropout", ms(self.dropout_bias_relu)),
            ("head+loss+head backward", ms(self.head_and_loss)),
            ("conv backward", ms(self.conv_backward)),
            ("optimizer", ms(self.optimizer)),
        ]
    }
}

/// One trainable tensor in the fused layout, its gradient and AdamW's moments.
#[derive(Debug, Clone, Default)]
struct Slot {
    value: Vec<f32>,
    grad: Vec<f32>,
    m1: Vec<f32>,
    m2: Vec<f32>,
}

impl Slot {
    fn new(value: Vec<f32>) -> Self {
        let n = value.len();
        Self {
            value,
            grad: vec![0.0; n],
            m1: vec![0.0; n],
            m2: vec![0.0; n],
        }
    }
}

/// A causal convolution in the fused layout: weight `[c_out][k][c_in]` (tap-major, the
/// im2col's column order; burn's is `[c_out][c_in][k]`).
#[derive(Debug, Clone)]
struct ConvSpec {
    c_in: usize,
    c_out: usize,
    k: usize,
    d: usize,
    w: usize,
    b: usize,
    /// Weight-norm magnitude `g` (then `w` is the direction `v`).
    g: Option<usize>,
}

#[derive(Debug, Clone)]
struct BlockSpec {
    conv1: ConvSpec,
    conv2: ConvSpec,
    /// The 1×1 residual convolution's weight `[c_out][c_in]` and bias.
    down: Option<(usize, usize)>,
    dropout: f64,
}

/// What the forward pass keeps for the backward pass, per block (buffers reused every step).
#[derive(Debug, Default)]
struct BlockActs {
    h1: Vec<f32>,
    h2: Vec<f32>,
    out: Vec<f32>,
    /// The factor a kept activation was scaled by (1 / keep, or 1 without dropout).
    scale: f32,
}

/// A convolution's effective weight (`g · v / ‖v‖` or `v`) of the current step, in the two
/// layouts its products read.
#[derive(Debug, Default, Clone)]
struct ConvWeights {
    /// `[c_out][k][c_in]`, the slot layout.
    w: Vec<f32>,
    /// `[k·c_in][c_out]`: B of the forward product (rows = the taps' input channels).
    fwd: Vec<f32>,
    /// `[k·c_out][c_in]`: B of the input gradient (rows = the adjoint taps' channels).
    bwd: Vec<f32>,
}

#[derive(Debug, Default, Clone)]
struct BlockWeights {
    conv1: ConvWeights,
    conv2: ConvWeights,
    /// The 1×1 residual convolution's weight as `[c_in][c_out]` (its slot is `[c_out][c_in]`).
    down_fwd: Vec<f32>,
}

/// One row group's share of the fused head: its head-weight and bias gradients and loss sum.
#[derive(Debug, Default)]
struct HeadPart {
    /// `[head_in][padded head_out]`.
    dw: Vec<f32>,
    db: Vec<f64>,
    loss: f64,
}

/// The head runs over tiles of this many scored steps of one crop: the tile's logits
/// (`64 × 368` values, 94 kB) stay in L2 from their product through the loss to the two
/// gradient products, so the `[batch · steps, 363]` logits never exist whole.
const HEAD_TILE: usize = 64;
/// Row groups of the fused head. Fixed (not the number of threads), so the head's gradient
/// sums in the same order however many threads there are.
const HEAD_GROUPS: usize = 8;

/// Reused gradient buffers of the backward pass.
#[derive(Debug, Default)]
struct GradBufs {
    /// The gradient at the current block's output, then at its input.
    out: Vec<f32>,
    a2: Vec<f32>,
    h1: Vec<f32>,
    a1: Vec<f32>,
    x: Vec<f32>,
    /// A weight gradient in its forward layout, `[k·c_in][c_out]`.
    wt: Vec<f32>,
}

/// The fused trainer of one [`Tcn`] (see the module docs).
pub(crate) struct FastTcn {
    /// The network the weights go back into (plain device).
    template: Tcn,
    blocks: Vec<BlockSpec>,
    head_w: usize,
    head_b: usize,
    /// Channels into the head and its outputs, `(2N+1) · classes`.
    head_in: usize,
    head_out: usize,
    /// `head_out` rounded up to whole 16-column micro-tiles (the padding is zero weights).
    head_pad: usize,
    classes: usize,
    slots: Vec<Slot>,
    /// Effective weights of the current step, by block.
    weights: Vec<BlockWeights>,
    /// The head's weight `[head_in][head_pad]` and its transpose `[head_pad][head_in]`.
    head_fwd: Vec<f32>,
    head_bwd: Vec<f32>,
    adam: AdamW,
    /// AdamW's step count.
    time: i32,
    input: Vec<f32>,
    acts: Vec<BlockActs>,
    grads: GradBufs,
    head_parts: Vec<HeadPart>,
    /// Zeros standing in for the taps before a crop's start (as long as the widest layer).
    zeros: Vec<f32>,
    /// The dropout mask's random words of one layer.
    words: Vec<u32>,
    pub timings: StepTimings,
}

/// burn `[c_out][c_in][k]` → fused `[c_out][k][c_in]`.
fn to_tap_major(w: &[f32], c_out: usize, c_in: usize, k: usize) -> Vec<f32> {
    let mut out = vec![0f32; w.len()];
    for o in 0..c_out {
        for i in 0..c_in {
            for j in 0..k {
                out[(o * k + j) * c_in + i] = w[(o * c_in + i) * k + j];
            }
        }
    }
    out
}

/// fused `[c_out][k][c_in]` → burn `[c_out][c_in][k]`.
fn to_channel_major(w: &[f32], c_out: usize, c_in: usize, k: usize) -> Vec<f32> {
    let mut out = vec![0f32; w.len()];
    for o in 0..c_out {
        for i in 0..c_in {
            for j in 0..k {
                out[(o * c_in + i) * k + j] = w[(o * k + j) * c_in + i];
            }
        }
    }
    out
}

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .try_into_vec::<f32>()
        .expect("TCN parameters are f32")
}

fn tensor<const D: usize>(v: Vec<f32>, shape: [usize; D], device: &Device) -> Tensor<D> {
    Tensor::from_data(TensorData::new(v, shape), device)
}

/// `dst[j][i] = src[i][j]` for a row-major `[rows][cols]` `src`, into `dst` (resized).
fn transpose_into(src: &[f32], rows: usize, cols: usize, dst: &mut Vec<f32>) {
    dst.clear();
    dst.resize(rows * cols, 0.0);
    for i in 0..rows {
        for j in 0..cols {
            dst[j * rows + i] = src[i * cols + j];
        }
    }
}

impl ConvWeights {
    /// The effective weight of `spec` from the slots, and its two product layouts.
    fn refresh(&mut self, spec: &ConvSpec, slots: &[Slot]) {
        let (c_out, c_in, k) = (spec.c_out, spec.c_in, spec.k);
        let row = k * c_in;
        self.w.clear();
        self.w.extend_from_slice(&slots[spec.w].value);
        if let Some(gi) = spec.g {
            let g = &slots[gi].value;
            for (o, r) in self.w.chunks_exact_mut(row).enumerate() {
                let n = r.iter().map(|&x| x * x).sum::<f32>().sqrt();
                let s = g[o] / n;
                r.iter_mut().for_each(|x| *x *= s);
            }
        }
        transpose_into(&self.w, c_out, row, &mut self.fwd);
        self.bwd.clear();
        self.bwd.resize(k * c_out * c_in, 0.0);
        for o in 0..c_out {
            for j in 0..k {
                let src = &self.w[(o * k + j) * c_in..(o * k + j + 1) * c_in];
                self.bwd[(j * c_out + o) * c_in..(j * c_out + o + 1) * c_in].copy_from_slice(src);
            }
        }
    }
}

impl FastTcn {
    /// A trainer starting from `net`'s weights (any device; they are read out), with fresh
    /// AdamW moments.
    pub fn new(net: &Tcn, adam: AdamW) -> Self {
        let device = Device::flex();
        // A plain-device copy: the weights are read from it and written back into it.
        let template = net.valid().fork(&device);
        let mut slots = Vec::new();
        let mut push = |v: Vec<f32>| {
            slots.push(Slot::new(v));
            slots.len() - 1
        };
        let conv_spec = |c: &CausalConv, push: &mut dyn FnMut(Vec<f32>) -> usize| {
            let [c_out, c_in, k] = c.conv.weight.val().dims();
            let w = push(to_tap_major(&values(c.conv.weight.val()), c_out, c_in, k));
            let b = push(match &c.conv.bias {
                Some(b) => values(b.val()),
                None => vec![0.0; c_out],
            });
            let g = c.weight_g.as_ref().map(|g| push(values(g.val())));
            ConvSpec {
                c_in,
                c_out,
                k,
                d: c.dilation(),
                w,
                b,
                g,
            }
        };
        let mut blocks = Vec::new();
        for block in &template.blocks {
            let conv1 = conv_spec(&block.conv1, &mut push);
            let conv2 = conv_spec(&block.conv2, &mut push);
            let down = block.downsample.as_ref().map(|d| {
                let [c_out, _, _] = d.weight.val().dims();
                let w = push(values(d.weight.val()));
                let b = push(match &d.bias {
                    Some(b) => values(b.val()),
                    None => vec![0.0; c_out],
                });
                (w, b)
            });
            blocks.push(BlockSpec {
                conv1,
                conv2,
                down,
                dropout: block.dropout,
            });
        }
        let [head_in, head_out] = template.head.weight.val().dims();
        let head_w = push(values(template.head.weight.val()));
        let head_b = push(match &template.head.bias {
            Some(b) => values(b.val()),
            None => vec![0.0; head_out],
        });
        let widest = blocks
            .iter()
            .flat_map(|b| [b.conv1.c_in, b.conv1.c_out, b.conv2.c_out])
            .max()
            .unwrap_or(1);
        let acts = (0..blocks.len()).map(|_| BlockActs::default()).collect();
        Self {
            classes: template.n_classes,
            template,
            weights: vec![BlockWeights::default(); blocks.len()],
            blocks,
            head_w,
            head_b,
            head_in,
            head_out,
            head_pad: head_out.div_ceil(gemm::NR) * gemm::NR,
            slots,
            head_fwd: Vec::new(),
            head_bwd: Vec::new(),
            adam,
            time: 0,
            input: Vec::new(),
            acts,
            grads: GradBufs::default(),
            head_parts: Vec::new(),
            zeros: vec![0.0; widest],
            words: Vec::new(),
            timings: StepTimings::default(),
        }
    }

    /// What the next step reads from the past: AdamW's step count and every slot's value and
    /// two moments, in slot order (a training checkpoint's stepper state).
    pub fn optimizer_state(&self) -> (i32, Vec<[&[f32]; 3]>) {
        let slots = self
            .slots
            .iter()
            .map(|s| [s.value.as_slice(), &s.m1, &s.m2])
            .collect();
        (self.time, slots)
    }

    /// Restores [`FastTcn::optimizer_state`]'s values; an error (and nothing changed) when
    /// their count or lengths are not this network's.
    pub fn restore_optimizer_state(
        &mut self,
        time: i32,
        slots: Vec<[Vec<f32>; 3]>,
    ) -> std::result::Result<(), String> {
        if slots.len() != self.slots.len() {
            return Err(format!(
                "the fused TCN state has {} tensors, the network {}",
                slots.len(),
                self.slots.len()
            ));
        }
        for (i, (s, new)) in self.slots.iter().zip(&slots).enumerate() {
            if let Some(v) = new.iter().find(|v| v.len() != s.value.len()) {
                return Err(format!(
                    "tensor {i} of the fused TCN state has {} values, the network's {}",
                    v.len(),
                    s.value.len()
                ));
            }
        }
        self.time = time;
        for (s, [value, m1, m2]) in self.slots.iter_mut().zip(slots) {
            (s.value, s.m1, s.m2) = (value, m1, m2);
        }
        Ok(())
    }

    /// `(classes, receptive field M + 1)`.
    pub fn geometry(&self) -> (usize, usize) {
        (self.classes, self.template.receptive_field())
    }

    /// The current weights as a burn [`Tcn`] on the plain device (the starting network's
    /// structure and parameter ids).
    pub fn to_tcn(&self) -> Tcn {
        let mut net = self.template.clone();
        let dev = &Device::flex();
        let conv_out = |spec: &ConvSpec, c: &mut CausalConv, slots: &[Slot]| {
            let (c_out, c_in, k) = (spec.c_out, spec.c_in, spec.k);
            let w = to_channel_major(&slots[spec.w].value, c_out, c_in, k);
            c.conv.weight = c
                .conv
                .weight
                .clone()
                .map(|_| tensor(w, [c_out, c_in, k], dev));
            if let Some(b) = c.conv.bias.take() {
                c.conv.bias = Some(b.map(|_| tensor(slots[spec.b].value.clone(), [c_out], dev)));
            }
            if let (Some(gi), Some(g)) = (spec.g, c.weight_g.take()) {
                c.weight_g = Some(g.map(|_| tensor(slots[gi].value.clone(), [c_out], dev)));
            }
        };
        for (spec, block) in self.blocks.iter().zip(net.blocks.iter_mut()) {
            conv_out(&spec.conv1, &mut block.conv1, &self.slots);
            conv_out(&spec.conv2, &mut block.conv2, &self.slots);
            if let (Some((w, b)), Some(down)) = (spec.down, block.downsample.as_mut()) {
                let [c_out, c_in, _] = down.weight.val().dims();
                let wv = self.slots[w].value.clone();
                down.weight = down
                    .weight
                    .clone()
                    .map(|_| tensor(wv, [c_out, c_in, 1], dev));
                if let Some(bias) = down.bias.take() {
                    let bv = self.slots[b].value.clone();
                    down.bias = Some(bias.map(|_| tensor(bv, [c_out], dev)));
                }
            }
        }
        let (hi, ho) = (self.head_in, self.head_out);
        let wv = self.slots[self.head_w].value.clone();
        net.head.weight = net.head.weight.clone().map(|_| tensor(wv, [hi, ho], dev));
        if let Some(bias) = net.head.bias.take() {
            let bv = self.slots[self.head_b].value.clone();
            net.head.bias = Some(bias.map(|_| tensor(bv, [ho], dev)));
        }
        net
    }

    /// Effective weights of every convolution and the head's padded layouts for this step.
    fn refresh_weights(&mut self) {
        for (spec, w) in self.blocks.iter().zip(self.weights.iter_mut()) {
            w.conv1.refresh(&spec.conv1, &self.slots);
            w.conv2.refresh(&spec.conv2, &self.slots);
            if let Some((wi, _)) = spec.down {
                let (c_out, c_in) = (spec.conv2.c_out, spec.conv1.c_in);
                transpose_into(&self.slots[wi].value, c_out, c_in, &mut w.down_fwd);
            }
        }
        let (hi, ho, hp) = (self.head_in, self.head_out, self.head_pad);
        let wh = &self.slots[self.head_w].value;
        self.head_fwd.clear();
        self.head_fwd.resize(hi * hp, 0.0);
        for (dst, src) in self.head_fwd.chunks_exact_mut(hp).zip(wh.chunks_exact(ho)) {
            dst[..ho].copy_from_slice(src);
        }
        transpose_into(&self.head_fwd, hi, hp, &mut self.head_bwd);
    }

    /// Forward pass of the blocks over a batch `[size][features][time]` (normalised inputs);
    /// the last block's output stays in `self.acts`. Dropout only with `rng`.
    fn forward(&mut self, x: &[f32], size: usize, time: usize, mut rng: Option<&mut ModelRng>) {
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

    /// Forward, loss and backward of a batch; gradients land in the slots. Returns the loss sum
    /// and count.
    fn loss_and_grads(
        &mut self,
        x: &[f32],
        targets: &[i8],
        size: usize,
        time: usize,
        skip: usize,
        rng: Option<&mut ModelRng>,
    ) -> (f64, usize) {
        self.forward(x, size, time, rng);
        let loss = self.head(targets, size, time, skip);
        self.backward(size, time);
        loss
    }

    /// The head fused with the loss, tile by tile (see [`HEAD_TILE`]): logits, softmax
    /// cross-entropy with the bias (the logits become their own gradient in place), the
    /// gradient at the last block's output into `self.grads.out` and the head's weight and bias
    /// gradients into their slots. Returns the loss sum and count.
    fn head(&mut self, targets: &[i8], size: usize, time: usize, skip: usize) -> (f64, usize) {
        let t0 = Instant::now();
        let steps = time - skip;
        let (c, hp, ho, classes) = (self.head_in, self.head_pad, self.head_out, self.classes);
        let per_row = ho / classes;
        assert_eq!(
            targets.len(),
            size * steps * per_row,
            "one target per scored step and offset"
        );
        let count = targets.iter().filter(|&&y| y >= 0).count();
        let scale = if count == 0 { 0.0 } else { 1.0 / count as f32 };
        let groups = HEAD_GROUPS.min(size).max(1);
        self.head_parts.resize_with(groups, HeadPart::default);
        for part in &mut self.head_parts {
            part.dw.clear();
            part.dw.resize(c * hp, 0.0);
            part.db.clear();
            part.db.resize(ho, 0.0);
            part.loss = 0.0;
        }
        let bounds: Vec<usize> = (0..=groups).map(|g| g * size / groups).collect();
        let rows = size * time;
        self.grads.out.clear();
        self.grads.out.resize(rows * c, 0.0);
        // Each group's crops, gradient rows and share, handed to threads round-robin.
        let mut work: Vec<Vec<(usize, &mut HeadPart, &mut [f32])>> = Vec::new();
        let threads = kernels::threads().clamp(1, groups);
        work.resize_with(threads, Vec::new);
        let mut rest: &mut [f32] = &mut self.grads.out;
        for (g, part) in self.head_parts.iter_mut().enumerate() {
            let (mine, tail) =
                std::mem::take(&mut rest).split_at_mut((bounds[g + 1] - bounds[g]) * time * c);
            rest = tail;
            work[g % threads].push((g, part, mine));
        }
        let last = &self.acts[self.blocks.len() - 1].out;
        let (head_fwd, head_bwd) = (&self.head_fwd, &self.head_bwd);
        let bias = &self.slots[self.head_b].value;
        let bounds = &bounds;
        let run = |list: Vec<(usize, &mut HeadPart, &mut [f32])>| {
            let mut z = vec![0f32; HEAD_TILE * hp];
            let mut scratch = Vec::new();
            for (g, part, out) in list {
                for b in bounds[g]..bounds[g + 1] {
                    for t0 in (0..steps).step_by(HEAD_TILE) {
                        let t1 = (t0 + HEAD_TILE).min(steps);
                        let n = t1 - t0;
                        let row0 = b * time + skip + t0;
                        let zt = &mut z[..n * hp];
                        let hs = &last[row0 * c..(row0 + n) * c];
                        gemm::rows_block(zt, hp, 0, &gemm::Dense { a: hs, k: c }, head_fwd, false);
                        let ys = &targets[(b * steps + t0) * per_row..(b * steps + t1) * per_row];
                        part.loss += kernels::loss_tile(
                            zt,
                            hp,
                            ys,
                            bias,
                            classes,
                            scale,
                            &mut part.db,
                            &mut scratch,
                        );
                        gemm::tn_block(&mut part.dw, hp, (0, c), hs, c, zt, hp, &[(0, 0, n)], true);
                        let local = (b - bounds[g]) * time + skip + t0;
                        gemm::rows_block(
                            &mut out[local * c..(local + n) * c],
                            c,
                            0,
                            &gemm::Dense { a: zt, k: hp },
                            head_bwd,
                            false,
                        );
                    }
                }
            }
        };
        if threads == 1 {
            for list in work {
                run(list);
            }
        } else {
            std::thread::scope(|scope| {
                let mut lists = work.into_iter();
                let first = lists.next();
                for list in lists {
                    let run = &run;
                    scope.spawn(move || run(list));
                }
                if let Some(list) = first {
                    run(list);
                }
            });
        }
        // The groups' shares, summed in group order.
        let mut loss = 0f64;
        let mut db = vec![0f64; ho];
        let gw = &mut self.slots[self.head_w].grad;
        gw.clear();
        gw.resize(c * ho, 0.0);
        for part in &self.head_parts {
            loss += part.loss;
            for (a, &v) in db.iter_mut().zip(&part.db) {
                *a += v;
            }
            for (dst, src) in gw.chunks_exact_mut(ho).zip(part.dw.chunks_exact(hp)) {
                for (d, &s) in dst.iter_mut().zip(&src[..ho]) {
                    *d += s;
                }
            }
        }
        for (o, a) in self.slots[self.head_b].grad.iter_mut().zip(db) {
            *o = a as f32;
        }
        self.timings.head_and_loss += t0.elapsed();
        (loss, count)
    }

    /// Backward through the blocks from the gradient at the last block's output in
    /// `self.grads.out`.
    fn backward(&mut self, size: usize, time: usize) {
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
            // Through the ReLU after the sum.
            let out = &acts.out;
            par_units(&mut g.out, 1, |i0, part| {
                for (gv, &o) in part.iter_mut().zip(&out[i0..]) {
                    if o <= 0.0 {
                        *gv = 0.0;
                    }
                }
            });
            // conv2: through dropout and ReLU; weight gradient from its input's taps, input
            // gradient through the adjoint taps (a transposed convolution, no col2im).
            masked_into(&g.out, &acts.h2, acts.scale, &mut g.a2);
            g.wt.resize(c2.k * c2.c_in * c_out, 0.0);
            gemm::conv_weight_grad(&mut g.wt, &acts.h1, c2.c_in, &g.a2, c_out, time, c2.k, c2.d);
            weight_grad(&mut self.slots, c2, &g.wt);
            col_sums(&g.a2, c_out, &mut self.slots[c2.b].grad);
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
            masked_into(&g.h1, &acts.h1, acts.scale, &mut g.a1);
            g.wt.resize(c1.k * c1.c_in * c1.c_out, 0.0);
            gemm::conv_weight_grad(&mut g.wt, x_in, c1.c_in, &g.a1, c1.c_out, time, c1.k, c1.d);
            weight_grad(&mut self.slots, c1, &g.wt);
            col_sums(&g.a1, c1.c_out, &mut self.slots[c1.b].grad);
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
                Some((wi, bi)) => {
                    let c_in = c1.c_in;
                    g.wt.resize(c_in * c_out, 0.0);
                    gemm::conv_weight_grad(&mut g.wt, x_in, c_in, &g.out, c_out, time, 1, 1);
                    transpose_into(&g.wt, c_in, c_out, &mut self.slots[wi].grad);
                    col_sums(&g.out, c_out, &mut self.slots[bi].grad);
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

    /// Per-parameter gradient clipping and AdamW, burn's arithmetic.
    fn adam_step(&mut self, lr: f64) {
        self.time += 1;
        let a = self.adam;
        let t = self.time;
        let c1 = 1f32 - a.beta_1.powi(t);
        let c2 = 1f32 - a.beta_2.powi(t);
        let decay = (1.0 - lr * f64::from(a.weight_decay)) as f32;
        let lr32 = lr as f32;
        let (f1, f2) = (1.0 - a.beta_1, 1.0 - a.beta_2);
        for s in &mut self.slots {
            if let Some(max) = a.clip_norm {
                let norm = s.grad.iter().map(|&g| g * g).sum::<f32>().sqrt();
                let coef = (max / (norm + f32::MIN_POSITIVE)).min(1.0);
                s.grad.iter_mut().for_each(|g| *g *= coef);
            }
            for (((w, &g), m1), m2) in s
                .value
                .iter_mut()
                .zip(&s.grad)
                .zip(&mut s.m1)
                .zip(&mut s.m2)
            {
                *m1 = *m1 * a.beta_1 + g * f1;
                *m2 = *m2 * a.beta_2 + g * g * f2;
                let delta = (*m1 / c1) / ((*m2 / c2).sqrt() + a.epsilon);
                *w = *w * decay - delta * lr32;
            }
        }
    }

    /// One optimiser step on `batch`, dropout drawn from `rng`; returns the mean loss (the step
    /// is not taken when it is not finite).
    pub fn step(&mut self, batch: &Batch, lr: f64, rng: &mut ModelRng) -> f64 {
        let (sum, count) = self.loss_and_grads(
            &batch.x,
            &batch.targets,
            batch.size,
            batch.input_len,
            batch.skip,
            Some(rng),
        );
        let mean = if count == 0 { 0.0 } else { sum / count as f64 };
        if mean.is_finite() {
            let t = Instant::now();
            self.adam_step(lr);
            self.timings.optimizer += t.elapsed();
        }
        self.timings.steps += 1;
        mean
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

/// The gradient through `h = relu(a) · mask` into `out`: `g · scale` where `h > 0`, else 0.
fn masked_into(g: &[f32], h: &[f32], scale: f32, out: &mut Vec<f32>) {
    out.resize(g.len(), 0.0);
    par_units(out, 1, |i0, part| {
        for ((o, &gv), &hv) in part.iter_mut().zip(&g[i0..]).zip(&h[i0..]) {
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

/// Slot gradients as burn-layout vectors, in the order of [`Tcn`]'s parameters, for the tests.
#[cfg(test)]
impl FastTcn {
    fn burn_layout_grads(&self) -> Vec<(String, Vec<f32>)> {
        let mut out = Vec::new();
        for (i, b) in self.blocks.iter().enumerate() {
            for (name, c) in [("conv1", &b.conv1), ("conv2", &b.conv2)] {
                out.push((
                    format!("blocks.{i}.{name}.weight"),
                    to_channel_major(&self.slots[c.w].grad, c.c_out, c.c_in, c.k),
                ));
                out.push((
                    format!("blocks.{i}.{name}.bias"),
                    self.slots[c.b].grad.clone(),
                ));
                if let Some(g) = c.g {
                    out.push((format!("blocks.{i}.{name}.g"), self.slots[g].grad.clone()));
                }
            }
            if let Some((w, bi)) = b.down {
                out.push((
                    format!("blocks.{i}.down.weight"),
                    self.slots[w].grad.clone(),
                ));
                out.push((format!("blocks.{i}.down.bias"), self.slots[bi].grad.clone()));
            }
        }
        out.push(("head.weight".into(), self.slots[self.head_w].grad.clone()));
        out.push(("head.bias".into(), self.slots[self.head_b].grad.clone()));
        out
    }
}
