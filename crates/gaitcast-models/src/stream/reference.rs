//! The first streaming TCN, unchanged: weights as `[out][tap][in]` dense rows, each
//! convolution's `k` taps copied out of its ring into a gathered vector, one dot product per
//! output (eight accumulators, so baseline SSE2 vectorises it), `f32::exp` per logit.
//!
//! [`TcnStreamer`](super::TcnStreamer) replaced it on the suit's path; this one stays as the
//! reference the fast path is tested against and as the baseline `benches/stream.rs` measures
//! it against in the same run.

use burn::prelude::*;

use crate::error::{ModelError, Result};
use crate::model::{Network, TrainedModel};
use crate::norm::Normalization;
use crate::tcn::{CausalConv, Tcn};

/// A dense layer `out = W · x + b` with `W` row-major `[out][in]`.
#[derive(Debug, Clone)]
pub(super) struct Dense {
    pub n_in: usize,
    pub n_out: usize,
    pub w: Vec<f32>,
    pub b: Vec<f32>,
}

impl Dense {
    fn apply(&self, x: &[f32], out: &mut [f32]) {
        for (o, y) in out.iter_mut().enumerate().take(self.n_out) {
            *y = self.b[o] + dot(&self.w[o * self.n_in..(o + 1) * self.n_in], x);
        }
    }
}

/// One causal dilated convolution with its input history.
#[derive(Debug, Clone)]
struct StreamConv {
    c_in: usize,
    kernel: usize,
    dilation: usize,
    /// Weights `[out][tap][in]`, tap 0 the oldest; as a dense layer over the gathered taps.
    dense: Dense,
    /// Ring of the last `(k−1)·d + 1` inputs, `[slot][in]`.
    ring: Vec<f32>,
    slots: usize,
    /// Slot of the newest input.
    head: usize,
    /// The `k` taps gathered oldest first, `[tap][in]`.
    taps: Vec<f32>,
}

impl StreamConv {
    fn new(conv: &CausalConv) -> Result<Self> {
        let ConvWeights {
            c_out,
            c_in,
            kernel,
            w,
            b,
        } = ConvWeights::of(conv)?;
        let mut dense_w = vec![0f32; c_out * kernel * c_in];
        for o in 0..c_out {
            for i in 0..c_in {
                for k in 0..kernel {
                    dense_w[(o * kernel + k) * c_in + i] = w[(o * c_in + i) * kernel + k];
                }
            }
        }
        let dilation = conv.dilation();
        let slots = (kernel - 1) * dilation + 1;
        Ok(Self {
            c_in,
            kernel,
            dilation,
            dense: Dense {
                n_in: kernel * c_in,
                n_out: c_out,
                w: dense_w,
                b,
            },
            ring: vec![0.0; slots * c_in],
            slots,
            head: slots - 1,
            taps: vec![0.0; kernel * c_in],
        })
    }

    fn push(&mut self, x: &[f32], out: &mut [f32]) {
        self.head = (self.head + 1) % self.slots;
        let c = self.c_in;
        self.ring[self.head * c..(self.head + 1) * c].copy_from_slice(x);
        for k in 0..self.kernel {
            // Tap k reads the input (k − 1 − k')·d steps back; tap k−1 is the newest.
            let back = (self.kernel - 1 - k) * self.dilation;
            let slot = (self.head + self.slots - back) % self.slots;
            self.taps[k * c..(k + 1) * c].copy_from_slice(&self.ring[slot * c..(slot + 1) * c]);
        }
        self.dense.apply(&self.taps, out);
    }

    fn reset(&mut self) {
        self.ring.fill(0.0);
        self.head = self.slots - 1;
    }
}

#[derive(Debug, Clone)]
struct StreamBlock {
    conv1: StreamConv,
    conv2: StreamConv,
    downsample: Option<Dense>,
    h1: Vec<f32>,
    h2: Vec<f32>,
    residual: Vec<f32>,
}

impl StreamBlock {
    fn push(&mut self, x: &[f32], out: &mut [f32]) {
        self.conv1.push(x, &mut self.h1);
        relu(&mut self.h1);
        self.conv2.push(&self.h1, &mut self.h2);
        relu(&mut self.h2);
        let residual: &[f32] = match &self.downsample {
            Some(d) => {
                d.apply(x, &mut self.residual);
                &self.residual
            }
            None => x,
        };
        for ((o, h), r) in out.iter_mut().zip(&self.h2).zip(residual) {
            *o = (h + r).max(0.0);
        }
    }
}

/// The first streamer, kept as the oracle of [`TcnStreamer`](super::TcnStreamer) and the
/// baseline of its benchmark: the same API, scalar code (see the module docs).
#[derive(Debug, Clone)]
pub struct ReferenceStreamer {
    norm: Normalization,
    blocks: Vec<StreamBlock>,
    head: Dense,
    window: usize,
    classes: usize,
    /// Block outputs; `acts[0]` is the normalised input.
    acts: Vec<Vec<f32>>,
    logits: Vec<f32>,
    probs: Vec<f32>,
    steps: u64,
}

impl ReferenceStreamer {
    /// A streamer of a trained TCN (an error for other architectures).
    pub fn new(model: &TrainedModel) -> Result<Self> {
        match &model.network {
            Network::Tcn(tcn) => Self::from_tcn(tcn, model.meta.normalization.clone()),
            Network::Transformer(_) => Err(ModelError::Config(
                "streaming with ring buffers needs a TCN; this model is a transformer".into(),
            )),
        }
    }

    /// A streamer of `tcn` whose inputs are normalised with `norm`.
    pub fn from_tcn(tcn: &Tcn, norm: Normalization) -> Result<Self> {
        let mut blocks = Vec::with_capacity(tcn.blocks.len());
        let mut acts = Vec::with_capacity(tcn.blocks.len() + 1);
        for block in &tcn.blocks {
            let conv1 = StreamConv::new(&block.conv1)?;
            let conv2 = StreamConv::new(&block.conv2)?;
            let c_out = conv2.dense.n_out;
            if acts.is_empty() {
                acts.push(vec![0.0; conv1.c_in]);
            }
            let downsample = block.downsample.as_ref().map(pointwise).transpose()?;
            blocks.push(StreamBlock {
                h1: vec![0.0; conv1.dense.n_out],
                h2: vec![0.0; c_out],
                residual: vec![0.0; c_out],
                conv1,
                conv2,
                downsample,
            });
            acts.push(vec![0.0; c_out]);
        }
        let head = linear(&tcn.head)?;
        if acts.first().map(Vec::len) != Some(norm.len()) {
            return Err(ModelError::Config(format!(
                "normalisation has {} features, the TCN reads {}",
                norm.len(),
                acts.first().map_or(0, Vec::len)
            )));
        }
        let window = tcn.window_len();
        let classes = tcn.n_classes;
        Ok(Self {
            norm,
            blocks,
            logits: vec![0.0; head.n_out],
            probs: vec![0.0; window * classes],
            head,
            window,
            classes,
            acts,
            steps: 0,
        })
    }

    /// Pushes one raw sample (features in the model's order) and returns the probabilities of
    /// the target window, `[2N+1][classes]`, offsets −N first.
    pub fn push(&mut self, sample: &[f32]) -> Result<&[f32]> {
        self.push_logits(sample)?;
        for (l, p) in self
            .logits
            .chunks_exact(self.classes)
            .zip(self.probs.chunks_exact_mut(self.classes))
        {
            let max = l.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            let mut sum = 0.0;
            for (pi, &li) in p.iter_mut().zip(l) {
                *pi = (li - max).exp();
                sum += *pi;
            }
            for pi in p.iter_mut() {
                *pi /= sum;
            }
        }
        Ok(&self.probs)
    }

    /// Pushes one raw sample and returns the logits, `[2N+1][classes]`.
    pub fn push_logits(&mut self, sample: &[f32]) -> Result<&[f32]> {
        let n = self.norm.len();
        if sample.len() != n {
            return Err(ModelError::Input(format!(
                "a sample has {} values, the model reads {n} features",
                sample.len()
            )));
        }
        for (f, (a, &v)) in self.acts[0].iter_mut().zip(sample).enumerate() {
            *a = self.norm.apply(f, v);
        }
        for (i, block) in self.blocks.iter_mut().enumerate() {
            let (done, rest) = self.acts.split_at_mut(i + 1);
            block.push(&done[i], &mut rest[0]);
        }
        let last = self.acts.last().map(Vec::as_slice).unwrap_or(&[]);
        self.head.apply(last, &mut self.logits);
        self.steps += 1;
        Ok(&self.logits)
    }

    /// Forgets the history: the next sample is treated as the first of a sequence.
    pub fn reset(&mut self) {
        for block in &mut self.blocks {
            block.conv1.reset();
            block.conv2.reset();
        }
        self.steps = 0;
    }

    /// 2N + 1.
    pub fn window_len(&self) -> usize {
        self.window
    }

    pub fn n_classes(&self) -> usize {
        self.classes
    }

    /// Samples pushed since the start or the last reset.
    pub fn steps(&self) -> u64 {
        self.steps
    }
}

/// A causal convolution's effective weights (weight norm folded in) and bias.
pub(super) struct ConvWeights {
    pub c_out: usize,
    pub c_in: usize,
    pub kernel: usize,
    /// `[out][in][tap]`, burn's layout; tap 0 the oldest.
    pub w: Vec<f32>,
    pub b: Vec<f32>,
}

impl ConvWeights {
    pub(super) fn of(conv: &CausalConv) -> Result<Self> {
        let weight = conv.effective_weight();
        let [c_out, c_in, kernel] = weight.dims();
        let w = read(weight.into_data())?;
        let b = match &conv.conv.bias {
            Some(b) => read(b.val().into_data())?,
            None => vec![0.0; c_out],
        };
        Ok(Self {
            c_out,
            c_in,
            kernel,
            w,
            b,
        })
    }
}

/// A 1×1 convolution as a dense layer.
pub(super) fn pointwise(conv: &burn::nn::conv::Conv1d) -> Result<Dense> {
    let [c_out, c_in, kernel] = conv.weight.dims();
    if kernel != 1 {
        return Err(ModelError::Config(format!(
            "expected a 1×1 convolution, found kernel {kernel}"
        )));
    }
    let w = read(conv.weight.val().into_data())?;
    let b = match &conv.bias {
        Some(b) => read(b.val().into_data())?,
        None => vec![0.0; c_out],
    };
    Ok(Dense {
        n_in: c_in,
        n_out: c_out,
        w,
        b,
    })
}

/// A linear layer (weights `[in, out]`) as a dense layer (`[out][in]`).
pub(super) fn linear(layer: &burn::nn::Linear) -> Result<Dense> {
    let [n_in, n_out] = layer.weight.dims();
    let w = read(layer.weight.val().into_data())?;
    let mut t = vec![0f32; n_in * n_out];
    for i in 0..n_in {
        for o in 0..n_out {
            t[o * n_in + i] = w[i * n_out + o];
        }
    }
    let b = match &layer.bias {
        Some(b) => read(b.val().into_data())?,
        None => vec![0.0; n_out],
    };
    Ok(Dense {
        n_in,
        n_out,
        w: t,
        b,
    })
}

fn read(data: TensorData) -> Result<Vec<f32>> {
    data.try_to_vec::<f32>()
        .map_err(|e| ModelError::Config(format!("reading TCN weights: {e:?}")))
}

fn relu(x: &mut [f32]) {
    for v in x {
        *v = v.max(0.0);
    }
}

/// Dot product with eight independent accumulators, so the compiler can vectorise it.
#[inline]
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for i in 0..8 {
            acc[i] += x[i] * y[i];
        }
    }
    let mut sum: f32 = acc.iter().sum();
    for (x, y) in ra.iter().zip(rb) {
        sum += x * y;
    }
    sum
}
