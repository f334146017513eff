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
//!
//! The trainer's state ([`FastTcn`] and its buffers) is defined here; its passes each have a
//! file: `layout` (burn's parameters in and out, a step's effective weights), `forward`,
//! `head` (the head fused with the loss and its backward), `backward`, `adamw`; the arithmetic
//! is [`gemm`]'s products and [`kernels`]' element-wise loops; `profile` times the parts.

mod adamw;
mod backward;
mod forward;
pub(crate) mod gemm;
mod head;
pub(crate) mod kernels;
mod layout;
mod profile;

pub(crate) use adamw::AdamW;
pub use profile::{StepTimings, profile_steps};

use std::time::Instant;

use crate::batch::Batch;
use crate::init::ModelRng;
use crate::tcn::Tcn;

/// What the fused step's products and loss run on here: AVX2+FMA when the CPU has them
/// (detected at run time), else plain arithmetic.
pub fn kernel_lanes() -> &'static str {
    if crate::simd::vectorised() {
        "AVX2+FMA"
    } else {
        "plain (no AVX2+FMA)"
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
    head_parts: Vec<head::HeadPart>,
    /// Zeros standing in for the taps before a crop's start (as long as the widest layer).
    zeros: Vec<f32>,
    pub timings: StepTimings,
}

impl FastTcn {
    /// `(classes, receptive field M + 1)`.
    pub fn geometry(&self) -> (usize, usize) {
        (self.classes, self.template.receptive_field())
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

#[cfg(test)]
mod tests;
