//! The fused TCN training step: forward, target-window loss, backward and AdamW of the
//! [`Tcn`] written out over plain buffers, with burn-flex doing only the matrix products.
//!
//! burn's autodiff path (`TrainKernel::Burn`) records every tensor operation of a step,
//! materialises the `[batch, steps, 2N+1, classes]` logits and their gradient as separate
//! tensors, allocates every intermediate afresh and runs AdamW as a dozen tensor operations per
//! parameter. This path computes the same step by hand:
//!
//! - each dilated causal convolution is one channels-last im2col and one GEMM (its backward two
//!   GEMMs and the adjoint col2im), bias, ReLU and the dropout mask fused in one pass;
//! - the head's product is followed by the loss *in place*: the logits buffer becomes the
//!   gradient, the head's bias is added and its gradient summed in the same pass
//!   ([`kernels::head_loss`]);
//! - weight normalisation and its backward, per-parameter gradient clipping and AdamW run on
//!   flat buffers with burn's formulas (`burn-optim`'s `AdamW`, `GradientClippingConfig::Norm`);
//! - buffers live across steps.
//!
//! It draws the dropout masks from the caller's generator in exactly the order and element
//! order of [`crate::tcn::TemporalBlock::forward`] (`[batch][channel][time]`), so a seed gives
//! the same masks, crops and shuffles on either path; the weights then differ only by float
//! rounding (the products sum in a different order). The trained weights go back into the
//! caller's burn [`Tcn`] (same parameter ids, same record), so saving, streaming and bundles
//! see a `Tcn` like any other.

pub(crate) mod kernels;
mod profile;

pub use profile::profile_steps;

#[cfg(test)]
mod tests;

use std::time::{Duration, Instant};

use burn::prelude::*;
use rand::Rng;

use crate::batch::Batch;
use crate::init::ModelRng;
use crate::tcn::{CausalConv, Tcn};
use kernels::{Mat, col_sums, col2im, head_loss, im2col, matmul, par_units};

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
    /// Input transpose, im2col, convolution GEMMs, residuals (forward).
    pub conv_forward: Duration,
    /// Bias, ReLU and dropout masks of the convolutions (forward).
    pub dropout_bias_relu: Duration,
    /// The head's GEMM (forward).
    pub head_forward: Duration,
    /// The fused loss (softmax, cross-entropy, gradient, bias gradient).
    pub loss: Duration,
    /// The head's two GEMMs (backward).
    pub head_backward: Duration,
    /// The convolutions' backward (GEMMs, col2im, masks).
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
            ("head forward", ms(self.head_forward)),
            ("loss", ms(self.loss)),
            ("head backward", ms(self.head_backward)),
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

/// What the forward pass keeps for the backward pass, per block.
#[derive(Debug, Default)]
struct BlockActs {
    col1: Vec<f32>,
    h1: Vec<f32>,
    col2: Vec<f32>,
    h2: Vec<f32>,
    out: Vec<f32>,
    /// The factor a kept activation was scaled by (1 / keep, or 1 without dropout).
    scale: f32,
}

/// The fused trainer of one [`Tcn`] (see the module docs).
pub(crate) struct FastTcn {
    device: Device,
    /// The network the weights go back into (plain device).
    template: Tcn,
    blocks: Vec<BlockSpec>,
    head_w: usize,
    head_b: usize,
    /// Channels into the head and its outputs, `(2N+1) · classes`.
    head_in: usize,
    head_out: usize,
    classes: usize,
    slots: Vec<Slot>,
    /// Effective convolution weights of the current step (`g · v / ‖v‖` or `v`), by slot.
    effective: Vec<Option<Vec<f32>>>,
    adam: AdamW,
    /// AdamW's step count.
    time: i32,
    input: Vec<f32>,
    acts: Vec<BlockActs>,
    /// The head's input rows (the scored steps of the last block's output).
    hs: Vec<f32>,
    /// The head's logits, then their gradient.
    z: Vec<f32>,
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
        let n_slots = slots.len();
        let acts = (0..blocks.len()).map(|_| BlockActs::default()).collect();
        Self {
            device,
            classes: template.n_classes,
            template,
            blocks,
            head_w,
            head_b,
            head_in,
            head_out,
            slots,
            effective: vec![None; n_slots],
            adam,
            time: 0,
            input: Vec::new(),
            acts,
            hs: Vec::new(),
            z: Vec::new(),
            timings: StepTimings::default(),
        }
    }

    /// `(classes, receptive field M + 1)`.
    pub fn geometry(&self) -> (usize, usize) {
        (self.classes, self.template.receptive_field())
    }

    /// The current weights as a burn [`Tcn`] on the plain device (the starting network's
    /// structure and parameter ids).
    pub fn to_tcn(&self) -> Tcn {
        let mut net = self.template.clone();
        let dev = &self.device;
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

    /// Effective weights of every convolution for this step.
    fn refresh_effective(&mut self) {
        for block in &self.blocks {
            for spec in [&block.conv1, &block.conv2] {
                let v = &self.slots[spec.w].value;
                self.effective[spec.w] = Some(match spec.g {
                    None => v.clone(),
                    Some(gi) => {
                        let g = &self.slots[gi].value;
                        let row = spec.k * spec.c_in;
                        let mut w = v.clone();
                        for (o, r) in w.chunks_exact_mut(row).enumerate() {
                            let n = r.iter().map(|&x| x * x).sum::<f32>().sqrt();
                            let s = g[o] / n;
                            r.iter_mut().for_each(|x| *x *= s);
                        }
                        w
                    }
                });
            }
        }
    }

    /// Forward pass over a batch `[size][features][time]` (normalised inputs); leaves the head's
    /// logits without bias, `[size · (time − skip)][head_out]`, in `self.z`. Dropout only with
    /// `rng`.
    fn forward(
        &mut self,
        x: &[f32],
        size: usize,
        time: usize,
        skip: usize,
        mut rng: Option<&mut ModelRng>,
    ) {
        let t0 = Instant::now();
        self.refresh_effective();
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
            let mut x_in = if i == 0 {
                std::mem::take(&mut self.input)
            } else {
                std::mem::take(&mut self.acts[i - 1].out)
            };
            let mut acts = std::mem::take(&mut self.acts[i]);
            let drop = if rng.is_some() && spec.dropout > 0.0 {
                Some(spec.dropout)
            } else {
                None
            };
            acts.scale = drop.map_or(1.0, |p| 1.0 / (1.0 - p) as f32);
            // conv1
            let c1 = &spec.conv1;
            im2col(&x_in, time, c1.c_in, c1.k, c1.d, &mut acts.col1);
            let mut w1 = self.effective[c1.w].take().unwrap_or_default();
            acts.h1 = matmul(
                &self.device,
                Mat::new(&mut acts.col1, rows, c1.k * c1.c_in),
                Mat::t(&mut w1, c1.c_out, c1.k * c1.c_in),
            );
            self.effective[c1.w] = Some(w1);
            let td = Instant::now();
            bias_relu_dropout(
                &mut acts.h1,
                &self.slots[c1.b].value,
                size,
                time,
                drop,
                rng.as_deref_mut(),
            );
            drop_time += td.elapsed();
            // conv2
            let c2 = &spec.conv2;
            im2col(&acts.h1, time, c2.c_in, c2.k, c2.d, &mut acts.col2);
            let mut w2 = self.effective[c2.w].take().unwrap_or_default();
            acts.h2 = matmul(
                &self.device,
                Mat::new(&mut acts.col2, rows, c2.k * c2.c_in),
                Mat::t(&mut w2, c2.c_out, c2.k * c2.c_in),
            );
            self.effective[c2.w] = Some(w2);
            let td = Instant::now();
            bias_relu_dropout(
                &mut acts.h2,
                &self.slots[c2.b].value,
                size,
                time,
                drop,
                rng.as_deref_mut(),
            );
            drop_time += td.elapsed();
            // residual and the ReLU after the sum
            let c_out = c2.c_out;
            acts.out = match spec.down {
                Some((wi, bi)) => {
                    let mut wd = std::mem::take(&mut self.slots[wi].value);
                    let mut r = matmul(
                        &self.device,
                        Mat::new(&mut x_in, rows, c1.c_in),
                        Mat::t(&mut wd, c_out, c1.c_in),
                    );
                    self.slots[wi].value = wd;
                    let bd = &self.slots[bi].value;
                    for row in r.chunks_exact_mut(c_out) {
                        row.iter_mut().zip(bd).for_each(|(v, &b)| *v += b);
                    }
                    r
                }
                None => x_in.clone(),
            };
            for (o, &h) in acts.out.iter_mut().zip(&acts.h2) {
                *o = (*o + h).max(0.0);
            }
            if i == 0 {
                self.input = x_in;
            } else {
                self.acts[i - 1].out = x_in;
            }
            self.acts[i] = acts;
        }
        let t1 = Instant::now();
        // The scored steps' rows of the last block's output.
        let steps = time - skip;
        let c = self.head_in;
        let last = &self.acts[self.blocks.len() - 1].out;
        self.hs.clear();
        self.hs.reserve(size * steps * c);
        for b in 0..size {
            self.hs
                .extend_from_slice(&last[(b * time + skip) * c..(b + 1) * time * c]);
        }
        let mut wh = std::mem::take(&mut self.slots[self.head_w].value);
        self.z = matmul(
            &self.device,
            Mat::new(&mut self.hs, size * steps, c),
            Mat::new(&mut wh, c, self.head_out),
        );
        self.slots[self.head_w].value = wh;
        let t2 = Instant::now();
        self.timings.conv_forward += (t1 - t0).saturating_sub(drop_time);
        self.timings.dropout_bias_relu += drop_time;
        self.timings.head_forward += t2 - t1;
    }

    /// Logits `[size][time − skip][head_out]` (bias included) without dropout: the network's
    /// inference forward, for the tests.
    #[cfg(test)]
    fn logits(&mut self, x: &[f32], size: usize, time: usize, skip: usize) -> Vec<f32> {
        self.forward(x, size, time, skip, None);
        let bias = &self.slots[self.head_b].value;
        let mut z = self.z.clone();
        for row in z.chunks_exact_mut(self.head_out) {
            row.iter_mut().zip(bias).for_each(|(v, &b)| *v += b);
        }
        z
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
        self.forward(x, size, time, skip, rng);
        let t0 = Instant::now();
        let hb = self.head_b;
        let mut db = std::mem::take(&mut self.slots[hb].grad);
        let loss = head_loss(
            &mut self.z,
            &self.slots[hb].value,
            targets,
            self.classes,
            &mut db,
        );
        self.slots[hb].grad = db;
        let t1 = Instant::now();
        self.backward(size, time, skip);
        self.timings.loss += t1 - t0;
        (loss.sum, loss.count)
    }

    /// Backward from the logits' gradient in `self.z`.
    fn backward(&mut self, size: usize, time: usize, skip: usize) {
        let t0 = Instant::now();
        let steps = time - skip;
        let (c, width) = (self.head_in, self.head_out);
        let rows = size * time;
        let dev = self.device.clone();
        let gwh = matmul(
            &dev,
            Mat::t(&mut self.hs, size * steps, c),
            Mat::new(&mut self.z, size * steps, width),
        );
        self.slots[self.head_w].grad = gwh;
        let mut wh = std::mem::take(&mut self.slots[self.head_w].value);
        let dhs = matmul(
            &dev,
            Mat::new(&mut self.z, size * steps, width),
            Mat::t(&mut wh, c, width),
        );
        self.slots[self.head_w].value = wh;
        let mut d_out = vec![0f32; rows * c];
        for b in 0..size {
            d_out[(b * time + skip) * c..(b + 1) * time * c]
                .copy_from_slice(&dhs[b * steps * c..(b + 1) * steps * c]);
        }
        let t1 = Instant::now();
        for i in (0..self.blocks.len()).rev() {
            let spec = self.blocks[i].clone();
            let (c1, c2) = (&spec.conv1, &spec.conv2);
            let c_out = c2.c_out;
            let mut acts = std::mem::take(&mut self.acts[i]);
            let mut x_in = if i == 0 {
                std::mem::take(&mut self.input)
            } else {
                std::mem::take(&mut self.acts[i - 1].out)
            };
            // Through the ReLU after the sum.
            for (g, &o) in d_out.iter_mut().zip(&acts.out) {
                if o <= 0.0 {
                    *g = 0.0;
                }
            }
            // conv2: through dropout and ReLU.
            let mut da2 = masked(&d_out, &acts.h2, acts.scale);
            let g2 = matmul(
                &dev,
                Mat::t(&mut da2, rows, c_out),
                Mat::new(&mut acts.col2, rows, c2.k * c2.c_in),
            );
            col_sums(&da2, c_out, &mut self.slots[c2.b].grad);
            let mut w2 = self.effective[c2.w].take().unwrap_or_default();
            let dcol2 = matmul(
                &dev,
                Mat::new(&mut da2, rows, c_out),
                Mat::new(&mut w2, c_out, c2.k * c2.c_in),
            );
            self.effective[c2.w] = Some(w2);
            self.weight_grad(c2, g2);
            let mut dh1 = Vec::new();
            col2im(&dcol2, time, c2.c_in, c2.k, c2.d, &mut dh1);
            drop(dcol2);
            // conv1
            let mut da1 = masked(&dh1, &acts.h1, acts.scale);
            let g1 = matmul(
                &dev,
                Mat::t(&mut da1, rows, c1.c_out),
                Mat::new(&mut acts.col1, rows, c1.k * c1.c_in),
            );
            col_sums(&da1, c1.c_out, &mut self.slots[c1.b].grad);
            let mut dx = Vec::new();
            if i > 0 {
                let mut w1 = self.effective[c1.w].take().unwrap_or_default();
                let dcol1 = matmul(
                    &dev,
                    Mat::new(&mut da1, rows, c1.c_out),
                    Mat::new(&mut w1, c1.c_out, c1.k * c1.c_in),
                );
                self.effective[c1.w] = Some(w1);
                col2im(&dcol1, time, c1.c_in, c1.k, c1.d, &mut dx);
            }
            self.weight_grad(c1, g1);
            // The residual path.
            match spec.down {
                Some((wi, bi)) => {
                    self.slots[wi].grad = matmul(
                        &dev,
                        Mat::t(&mut d_out, rows, c_out),
                        Mat::new(&mut x_in, rows, c1.c_in),
                    );
                    col_sums(&d_out, c_out, &mut self.slots[bi].grad);
                    if i > 0 {
                        let mut wd = std::mem::take(&mut self.slots[wi].value);
                        let dr = matmul(
                            &dev,
                            Mat::new(&mut d_out, rows, c_out),
                            Mat::new(&mut wd, c_out, c1.c_in),
                        );
                        self.slots[wi].value = wd;
                        dx.iter_mut().zip(&dr).for_each(|(a, &b)| *a += b);
                    }
                }
                None => {
                    if i > 0 {
                        dx.iter_mut().zip(&d_out).for_each(|(a, &b)| *a += b);
                    }
                }
            }
            if i == 0 {
                self.input = x_in;
            } else {
                self.acts[i - 1].out = x_in;
            }
            self.acts[i] = acts;
            d_out = dx;
        }
        let t2 = Instant::now();
        self.timings.head_backward += t1 - t0;
        self.timings.conv_backward += t2 - t1;
    }

    /// Stores the gradient of a convolution's parameters from that of its effective weight
    /// (through the weight normalisation when there is one).
    fn weight_grad(&mut self, spec: &ConvSpec, g_eff: Vec<f32>) {
        match spec.g {
            None => self.slots[spec.w].grad = g_eff,
            Some(gi) => {
                // w = g·v/n: dg = (dw·v)/n, dv = (g/n)·(dw − (dw·v)/n²·v).
                let row = spec.k * spec.c_in;
                let mut gv = vec![0f32; g_eff.len()];
                let mut gg = vec![0f32; spec.c_out];
                for o in 0..spec.c_out {
                    let v = &self.slots[spec.w].value[o * row..(o + 1) * row];
                    let dw = &g_eff[o * row..(o + 1) * row];
                    let g = self.slots[gi].value[o];
                    let n2: f32 = v.iter().map(|&x| x * x).sum();
                    let n = n2.sqrt();
                    let dot: f32 = dw.iter().zip(v).map(|(a, b)| a * b).sum();
                    gg[o] = dot / n;
                    for ((out, &d), &x) in gv[o * row..(o + 1) * row].iter_mut().zip(dw).zip(v) {
                        *out = g / n * (d - dot / n2 * x);
                    }
                }
                self.slots[spec.w].grad = gv;
                self.slots[gi].grad = gg;
            }
        }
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
fn bias_relu_dropout(
    x: &mut [f32],
    bias: &[f32],
    size: usize,
    time: usize,
    drop: Option<f64>,
    rng: Option<&mut ModelRng>,
) {
    let c = bias.len();
    match (drop, rng) {
        (Some(p), Some(rng)) => {
            // The mask of `crate::init::dropout_mask`: keep when u < 1 − p, scaled by 1/(1 − p).
            let keep = (1.0 - p) as f32;
            let scale = 1.0 / keep;
            for b in 0..size {
                let block = &mut x[b * time * c..(b + 1) * time * c];
                for (ch, &bc) in bias.iter().enumerate() {
                    for t in 0..time {
                        let v = &mut block[t * c + ch];
                        let kept = rng.random::<f32>() < keep;
                        *v = if kept {
                            (*v + bc).max(0.0) * scale
                        } else {
                            0.0
                        };
                    }
                }
            }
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

/// The gradient through `h = relu(a) · mask`: `g · scale` where `h > 0`, else 0.
fn masked(g: &[f32], h: &[f32], scale: f32) -> Vec<f32> {
    let mut out = g.to_vec();
    par_units(&mut out, 1, |i0, part| {
        for (o, &h) in part.iter_mut().zip(&h[i0..]) {
            *o = if h > 0.0 { *o * scale } else { 0.0 };
        }
    });
    out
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
