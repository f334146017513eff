//! The fused layout of a [`Tcn`]'s parameters and burn's: reading a network in
//! ([`FastTcn::new`]), the effective weights of a step in the layouts its products read, and
//! writing the trained weights back into the network ([`FastTcn::to_tcn`]).

use burn::prelude::*;

use super::{
    AdamW, BlockActs, BlockSpec, BlockWeights, ConvSpec, ConvWeights, FastTcn, GradBufs, Slot,
    StepTimings, gemm,
};
use crate::tcn::{CausalConv, Tcn};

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
pub(super) fn to_channel_major(w: &[f32], c_out: usize, c_in: usize, k: usize) -> Vec<f32> {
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
pub(super) fn transpose_into(src: &[f32], rows: usize, cols: usize, dst: &mut Vec<f32>) {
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
            timings: StepTimings::default(),
        }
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
    pub(super) fn refresh_weights(&mut self) {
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
}

/// Slot gradients as burn-layout vectors, in the order of [`Tcn`]'s parameters, for the tests.
#[cfg(test)]
impl FastTcn {
    pub(super) fn burn_layout_grads(&self) -> Vec<(String, Vec<f32>)> {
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
