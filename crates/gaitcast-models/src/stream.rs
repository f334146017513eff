//! Streaming inference for the TCN: one sample in, the target window out.
//!
//! [`TcnStreamer`] holds the TCN's weights laid out once, at load time, for a matrix–vector
//! kernel (weight norm folded in; per layer `[tap][in][out]` in groups of output vectors, every
//! layer back to back in one arena in the order a push reads them; the head's outputs
//! reordered class-major so the softmax runs on whole vectors) and, per convolution, a ring
//! buffer of the last `(k−1)·d + 1` inputs it saw, read at its dilation. A new sample is
//! normalised, pushed through every layer and the head, and the head's logits are turned into
//! probabilities: the cost of a step is one matrix–vector product per layer (≈ 66 k
//! multiply-adds for the paper's network), independent of the history length, and a push
//! allocates nothing.
//!
//! The arithmetic (`kernel`) runs on AVX2 + FMA when the CPU has them — detected at run time
//! through `pulp`, in safe code, since the crate is built for baseline x86-64 — and on portable
//! code otherwise ([`StreamKernel`]). [`ReferenceStreamer`] is the first streamer, scalar and
//! unchanged, kept as the oracle the tests compare against and as the benchmark's baseline;
//! [`timing`] is what the benchmarks time pushes with.
//!
//! The buffers start at zero, which is what the causal padding of the full-sequence pass feeds
//! every layer before the first sample, so the streamer's output at step `t` equals
//! [`TrainedModel::predict_sequence`](crate::TrainedModel::predict_sequence) at `t` (to float
//! rounding: the sums are taken in another order, and `exp` is a polynomial good to about one
//! ulp; within 1e-5, tested).
//!
//! ```
//! # use gaitcast_models::{TrainedModel, TcnStreamer};
//! # use gaitcast_models::ModelError;
//! # fn run(model: &TrainedModel, samples: &[[f32; 2]]) -> Result<(), ModelError> {
//! let mut stream = TcnStreamer::new(model)?;
//! let centre = stream.window_len() / 2; // offset 0
//! for sample in samples {
//!     let probs = stream.push(sample)?; // [2N+1][3], offsets −N..=N
//!     let now = &probs[centre * 3..][..3];
//!     # let _ = now;
//! }
//! # Ok(()) }
//! ```

mod kernel;
mod reference;
pub mod timing;

pub use reference::ReferenceStreamer;

use crate::error::{ModelError, Result};
use crate::model::{Network, TrainedModel};
use crate::norm::Normalization;
use crate::simd::{LANES, Lanes, Portable, Tile};
use crate::tcn::{CausalConv, Tcn};
use kernel::{Panel, Segments};
use reference::{ConvWeights, linear, pointwise};

/// The instruction set a [`TcnStreamer`] computes with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StreamKernel {
    /// 256-bit vectors with fused multiply-add (x86-64 with AVX2 and FMA).
    Avx2Fma,
    /// Plain Rust, whatever the target gives (SSE2 on baseline x86-64), no FMA.
    Portable,
}

impl StreamKernel {
    /// The fastest kernel this CPU runs.
    pub fn best() -> Self {
        if Self::Avx2Fma.is_available() {
            Self::Avx2Fma
        } else {
            Self::Portable
        }
    }

    /// Whether this CPU runs the kernel.
    pub fn is_available(self) -> bool {
        match self {
            Self::Avx2Fma => avx2().is_some(),
            Self::Portable => true,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Avx2Fma => "avx2-fma",
            Self::Portable => "portable",
        }
    }
}

#[cfg(target_arch = "x86_64")]
fn avx2() -> Option<crate::simd::Avx2> {
    crate::simd::Avx2::detect()
}

#[cfg(not(target_arch = "x86_64"))]
fn avx2() -> Option<std::convert::Infallible> {
    None
}

/// A kernel with its proof of availability.
#[derive(Debug, Clone, Copy)]
enum Isa {
    #[cfg(target_arch = "x86_64")]
    Avx2(crate::simd::Avx2),
    Portable,
}

impl Isa {
    fn of(kernel: StreamKernel) -> Result<Self> {
        let isa = match kernel {
            #[cfg(target_arch = "x86_64")]
            StreamKernel::Avx2Fma => avx2().map(Isa::Avx2),
            #[cfg(not(target_arch = "x86_64"))]
            StreamKernel::Avx2Fma => None,
            StreamKernel::Portable => Some(Isa::Portable),
        };
        isa.ok_or_else(|| {
            ModelError::Config(format!(
                "the {} streaming kernel needs a CPU with AVX2 and FMA; this one has neither \
                 or not both",
                kernel.name()
            ))
        })
    }

    fn kernel(self) -> StreamKernel {
        match self {
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2(_) => StreamKernel::Avx2Fma,
            Isa::Portable => StreamKernel::Portable,
        }
    }
}

/// One causal dilated convolution: its panel and its input history.
#[derive(Debug, Clone)]
struct Conv {
    panel: Panel,
    c_in: usize,
    kernel: usize,
    dilation: usize,
    /// Ring of the last `(k−1)·d + 1` inputs, `[slot][in]`.
    ring: Vec<f32>,
    slots: usize,
    /// Slot of the newest input.
    head: usize,
    /// Where in `ring` each tap's input starts, oldest tap first (rewritten every push).
    starts: Vec<usize>,
}

impl Conv {
    fn new(arena: &mut Vec<Tile>, conv: &CausalConv) -> Result<Self> {
        let ConvWeights {
            c_out,
            c_in,
            kernel,
            w,
            b,
        } = ConvWeights::of(conv)?;
        // Input j of the product is tap j / c_in, channel j % c_in: the taps oldest first.
        let panel = Panel::build(
            arena,
            kernel * c_in,
            c_out,
            |j, o| w[(o * c_in + j % c_in) * kernel + j / c_in],
            &b,
        );
        let dilation = conv.dilation();
        let slots = (kernel - 1) * dilation + 1;
        Ok(Self {
            panel,
            c_in,
            kernel,
            dilation,
            ring: vec![0.0; slots * c_in],
            slots,
            head: slots - 1,
            starts: vec![0; kernel],
        })
    }

    #[inline(always)]
    fn push<L: Lanes>(&mut self, l: L, arena: &[Tile], x: &[f32], out: &mut [Tile]) {
        let c = self.c_in;
        // No integer division on this path (a push runs six of these): the ring's indices
        // wrap by one comparison each.
        self.head += 1;
        if self.head == self.slots {
            self.head = 0;
        }
        self.ring[self.head * c..(self.head + 1) * c].copy_from_slice(x);
        for (k, start) in self.starts.iter_mut().enumerate() {
            // Tap k reads the input (k − 1 − k)·d steps back; tap k − 1 is the newest.
            let back = (self.kernel - 1 - k) * self.dilation;
            let slot = if back > self.head {
                self.head + self.slots - back
            } else {
                self.head - back
            };
            *start = slot * c;
        }
        let x = Segments {
            base: &self.ring,
            starts: &self.starts,
            len: c,
        };
        kernel::gemv(l, arena, &self.panel, x, out);
    }

    fn reset(&mut self) {
        self.ring.fill(0.0);
        self.head = self.slots - 1;
    }
}

/// One residual block and its intermediate vectors (padded to whole [`Tile`]s).
#[derive(Debug, Clone)]
struct Block {
    conv1: Conv,
    conv2: Conv,
    downsample: Option<Panel>,
    c_out: usize,
    h1: Vec<Tile>,
    h2: Vec<Tile>,
    residual: Vec<Tile>,
}

impl Block {
    #[inline(always)]
    fn push<L: Lanes>(&mut self, l: L, arena: &[Tile], x: &[f32], out: &mut [f32]) {
        let c = self.c_out;
        self.conv1.push(l, arena, x, &mut self.h1);
        let h1 = &mut self.h1.as_flattened_mut()[..c];
        kernel::relu(h1);
        self.conv2.push(l, arena, h1, &mut self.h2);
        let h2 = &mut self.h2.as_flattened_mut()[..c];
        kernel::relu(h2);
        let residual: &[f32] = match &self.downsample {
            Some(p) => {
                let x = Segments {
                    base: x,
                    starts: &[0],
                    len: x.len(),
                };
                kernel::gemv(l, arena, p, x, &mut self.residual);
                &self.residual.as_flattened()[..c]
            }
            None => x,
        };
        kernel::add_relu(h2, residual, out);
    }
}

/// The network's layout and state: everything a push touches, apart from the normalisation.
#[derive(Debug, Clone)]
struct Net {
    /// Every panel's weights, in the order a push reads them.
    arena: Vec<Tile>,
    blocks: Vec<Block>,
    head: Panel,
    window: usize,
    /// Block outputs; `acts[0]` is the normalised input.
    acts: Vec<Vec<f32>>,
    /// The head's output, class-major `[class][offset]`, padded.
    logits: Vec<Tile>,
    scratch: Vec<f32>,
    exps: Vec<f32>,
    probs: Vec<f32>,
}

impl Net {
    /// Pushes `acts[0]` through the blocks and the head, and the softmax when `probs`.
    #[inline(always)]
    fn forward<L: Lanes>(&mut self, l: L, probs: bool) {
        let arena = &self.arena;
        for (i, block) in self.blocks.iter_mut().enumerate() {
            let (done, rest) = self.acts.split_at_mut(i + 1);
            block.push(l, arena, &done[i], &mut rest[0]);
        }
        let last = self.acts.last().map(Vec::as_slice).unwrap_or(&[]);
        let x = Segments {
            base: last,
            starts: &[0],
            len: last.len(),
        };
        kernel::gemv(l, arena, &self.head, x, &mut self.logits);
        if probs {
            kernel::softmax_class_major(
                l,
                self.logits.as_flattened(),
                self.window,
                &mut self.scratch,
                &mut self.exps,
                &mut self.probs,
            );
        }
    }
}

/// Per-sample TCN inference with a ring buffer per convolution (see the module docs).
#[derive(Debug, Clone)]
pub struct TcnStreamer {
    norm: Normalization,
    isa: Isa,
    net: Net,
    classes: usize,
    /// The logits in the API's order `[offset][class]`, filled by [`Self::push_logits`].
    logits: Vec<f32>,
    steps: u64,
}

impl TcnStreamer {
    /// A streamer of a trained TCN (an error for other architectures), on the fastest kernel
    /// this CPU runs.
    pub fn new(model: &TrainedModel) -> Result<Self> {
        Self::with_kernel(model, StreamKernel::best())
    }

    /// A streamer of a trained TCN on `kernel` (an error when this CPU does not run it).
    pub fn with_kernel(model: &TrainedModel, kernel: StreamKernel) -> Result<Self> {
        match &model.network {
            Network::Tcn(tcn) => Self::build(tcn, model.meta.normalization.clone(), kernel),
            Network::Transformer(_) => Err(ModelError::Config(
                "streaming with ring buffers needs a TCN; this model is a transformer".into(),
            )),
        }
    }

    /// A streamer of `tcn` whose inputs are normalised with `norm`.
    pub fn from_tcn(tcn: &Tcn, norm: Normalization) -> Result<Self> {
        Self::build(tcn, norm, StreamKernel::best())
    }

    fn build(tcn: &Tcn, norm: Normalization, kernel: StreamKernel) -> Result<Self> {
        let isa = Isa::of(kernel)?;
        let bad = |m: String| Err(ModelError::Config(format!("streaming TCN: {m}")));
        let Some(first) = tcn.blocks.first() else {
            return bad("the network has no residual blocks".into());
        };
        let mut arena = Vec::new();
        let mut blocks = Vec::with_capacity(tcn.blocks.len());
        let mut acts = vec![vec![0.0; first.conv1.conv.weight.dims()[1]]];
        for (i, block) in tcn.blocks.iter().enumerate() {
            let conv1 = Conv::new(&mut arena, &block.conv1)?;
            let conv2 = Conv::new(&mut arena, &block.conv2)?;
            let c_in = acts[i].len();
            let c_out = conv1.panel.n_out();
            if conv1.c_in != c_in || conv2.c_in != c_out || conv2.panel.n_out() != c_out {
                return bad(format!(
                    "block {i}: convolutions {}→{} and {}→{} do not chain from {c_in} channels",
                    conv1.c_in,
                    c_out,
                    conv2.c_in,
                    conv2.panel.n_out()
                ));
            }
            let downsample = match &block.downsample {
                Some(conv) => {
                    let d = pointwise(conv)?;
                    if d.n_in != c_in || d.n_out != c_out {
                        return bad(format!(
                            "block {i}: the residual 1×1 convolution maps {}→{}, the block \
                             {c_in}→{c_out}",
                            d.n_in, d.n_out
                        ));
                    }
                    let p = Panel::build(&mut arena, c_in, c_out, |j, o| d.w[o * c_in + j], &d.b);
                    Some(p)
                }
                None if c_in != c_out => {
                    return bad(format!(
                        "block {i} maps {c_in}→{c_out} channels without a residual convolution"
                    ));
                }
                None => None,
            };
            let vecs = c_out.div_ceil(LANES);
            blocks.push(Block {
                conv1,
                conv2,
                downsample,
                c_out,
                h1: vec![[0.0; LANES]; vecs],
                h2: vec![[0.0; LANES]; vecs],
                residual: vec![[0.0; LANES]; vecs],
            });
            acts.push(vec![0.0; c_out]);
        }
        if acts[0].len() != norm.len() {
            return Err(ModelError::Config(format!(
                "normalisation has {} features, the TCN reads {}",
                norm.len(),
                acts[0].len()
            )));
        }
        let window = tcn.window_len();
        let classes = tcn.n_classes;
        let dense = linear(&tcn.head)?;
        let last = acts.last().map_or(0, Vec::len);
        if dense.n_in != last || dense.n_out != window * classes {
            return bad(format!(
                "the head maps {}→{}, the network gives {last} channels and wants {window} \
                 offsets × {classes} classes",
                dense.n_in, dense.n_out
            ));
        }
        // Output c·window + o of the panel is the burn head's output o·classes + c.
        let head = Panel::build(
            &mut arena,
            last,
            window * classes,
            |j, o| dense.w[((o % window) * classes + o / window) * last + j],
            &(0..window * classes)
                .map(|o| dense.b[(o % window) * classes + o / window])
                .collect::<Vec<_>>(),
        );
        let logits = vec![[0.0; LANES]; head.vecs()];
        Ok(Self {
            norm,
            isa,
            net: Net {
                arena,
                blocks,
                head,
                window,
                acts,
                logits,
                scratch: vec![0.0; window],
                exps: vec![0.0; window * classes],
                probs: vec![0.0; window * classes],
            },
            classes,
            logits: vec![0.0; window * classes],
            steps: 0,
        })
    }

    /// Pushes one raw sample (features in the model's order) and returns the probabilities of
    /// the target window, `[2N+1][classes]`, offsets −N first.
    pub fn push(&mut self, sample: &[f32]) -> Result<&[f32]> {
        self.step(sample, true)?;
        Ok(&self.net.probs)
    }

    /// Pushes one raw sample and returns the logits, `[2N+1][classes]`.
    pub fn push_logits(&mut self, sample: &[f32]) -> Result<&[f32]> {
        self.step(sample, false)?;
        let (w, c) = (self.net.window, self.classes);
        let cm = self.net.logits.as_flattened();
        for (o, row) in self.logits.chunks_exact_mut(c).enumerate() {
            for (k, v) in row.iter_mut().enumerate() {
                *v = cm[k * w + o];
            }
        }
        Ok(&self.logits)
    }

    fn step(&mut self, sample: &[f32], probs: bool) -> Result<()> {
        let n = self.norm.len();
        if sample.len() != n {
            return Err(ModelError::Input(format!(
                "a sample has {} values, the model reads {n} features",
                sample.len()
            )));
        }
        for (f, (a, &v)) in self.net.acts[0].iter_mut().zip(sample).enumerate() {
            *a = self.norm.apply(f, v);
        }
        let net = &mut self.net;
        match self.isa {
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2(avx) => avx.run(
                #[inline(always)]
                |l| net.forward(l, probs),
            ),
            Isa::Portable => net.forward(Portable, probs),
        }
        self.steps += 1;
        Ok(())
    }

    /// Bytes of weights (and padding) a push reads: the laid-out arena of every layer.
    pub fn weight_bytes(&self) -> usize {
        std::mem::size_of_val(self.net.arena.as_slice())
    }

    /// Reads every weight once, on this streamer's kernel, and returns their sum: what a push
    /// costs in memory traffic alone (no products, no activations), the floor a push is timed
    /// against in the benchmarks.
    pub fn read_weights(&self) -> f32 {
        let arena = &self.net.arena;
        match self.isa {
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2(avx) => avx.run(
                #[inline(always)]
                |l| kernel::read_all(l, arena),
            ),
            Isa::Portable => kernel::read_all(Portable, arena),
        }
    }

    /// Forgets the history: the next sample is treated as the first of a sequence.
    pub fn reset(&mut self) {
        for block in &mut self.net.blocks {
            block.conv1.reset();
            block.conv2.reset();
        }
        self.steps = 0;
    }

    /// The kernel this streamer computes with.
    pub fn kernel(&self) -> StreamKernel {
        self.isa.kernel()
    }

    /// 2N + 1.
    pub fn window_len(&self) -> usize {
        self.net.window
    }

    pub fn n_classes(&self) -> usize {
        self.classes
    }

    /// Samples pushed since the start or the last reset.
    pub fn steps(&self) -> u64 {
        self.steps
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Architecture;
    use crate::tcn::TcnConfig;
    use crate::testutil::{max_diff, toy_sequence, untrained};
    use crate::transformer::TransformerConfig;

    /// The kernels this machine runs (the portable one everywhere).
    fn kernels() -> Vec<StreamKernel> {
        [StreamKernel::Avx2Fma, StreamKernel::Portable]
            .into_iter()
            .filter(|k| k.is_available())
            .collect()
    }

    fn stream_all(stream: &mut TcnStreamer, seq: &gaitcast_data::Sequence) -> Vec<f32> {
        let mut out = Vec::new();
        for t in 0..seq.len() {
            let sample = [seq.columns[0][t], seq.columns[1][t]];
            out.extend_from_slice(stream.push(&sample).expect("two features"));
        }
        out
    }

    #[test]
    fn streaming_equals_the_full_sequence_pass() {
        for weight_norm in [false, true] {
            let arch = Architecture::Tcn(TcnConfig::new(2).with_weight_norm(weight_norm));
            let model = untrained(arch, 11);
            let seq = toy_sequence("s", "u1", 300, 5);
            let batch = model.predict_sequence(&seq).expect("predicts");
            for kernel in kernels() {
                let mut stream = TcnStreamer::with_kernel(&model, kernel).expect("a TCN");
                assert_eq!(stream.kernel(), kernel);
                let streamed = stream_all(&mut stream, &seq);
                assert_eq!(streamed.len(), 300 * 121 * 3);
                let d = max_diff(&batch, &streamed);
                assert!(d < 1e-5, "{kernel:?}: streaming differs from batch by {d}");
                // Logits too, on a fresh history.
                stream.reset();
                assert_eq!(stream.steps(), 0);
                let again = stream_all(&mut stream, &seq);
                assert_eq!(again, streamed, "reset must restore the initial state");
            }
        }
    }

    /// The fast path against the first streamer, probabilities and logits, on every kernel:
    /// the paper's network (with and without weight norm) and one whose widths are no multiple
    /// of the vector length (channels 5 → 12 → 12, an identity residual in the last block,
    /// kernel 3, mixed dilations, N = 4, a head of 27 outputs).
    #[test]
    fn fast_path_equals_the_reference_streamer() {
        let configs = [
            TcnConfig::new(2),
            TcnConfig::new(2).with_weight_norm(true),
            TcnConfig::new(2)
                .with_channels(vec![5, 12, 12])
                .with_kernel_size(3)
                .with_dilations(vec![1, 3, 2])
                .with_target_half(4),
        ];
        for (i, config) in configs.into_iter().enumerate() {
            let model = untrained(Architecture::Tcn(config), 100 + i as u64);
            let seq = toy_sequence("s", "u1", 400, 7 + i as u64);
            for kernel in kernels() {
                let mut fast = TcnStreamer::with_kernel(&model, kernel).expect("a TCN");
                let mut reference = ReferenceStreamer::new(&model).expect("a TCN");
                assert_eq!(fast.window_len(), reference.window_len());
                let (mut worst_p, mut worst_l) = (0f32, 0f32);
                for t in 0..seq.len() {
                    let sample = [seq.columns[0][t], seq.columns[1][t]];
                    let want = reference.push(&sample).expect("pushes").to_vec();
                    let got = fast.push(&sample).expect("pushes");
                    worst_p = worst_p.max(max_diff(got, &want));
                    // The logits of the same sample pushed again into both: their histories
                    // stay equal.
                    let want = reference.push_logits(&sample).expect("pushes").to_vec();
                    let got = fast.push_logits(&sample).expect("pushes");
                    let scale = want.iter().fold(1f32, |m, v| m.max(v.abs()));
                    worst_l = worst_l.max(max_diff(got, &want) / scale);
                }
                assert!(
                    worst_p < 1e-5,
                    "config {i}, {kernel:?}: probabilities off by {worst_p}"
                );
                assert!(
                    worst_l < 1e-5,
                    "config {i}, {kernel:?}: logits off by {worst_l}"
                );
                assert_eq!(fast.steps(), reference.steps());
            }
        }
    }

    #[test]
    fn the_kernels_agree_with_each_other() {
        let model = untrained(Architecture::Tcn(TcnConfig::new(2)), 5);
        let seq = toy_sequence("s", "u1", 200, 2);
        let outputs: Vec<Vec<f32>> = kernels()
            .into_iter()
            .map(|k| {
                stream_all(
                    &mut TcnStreamer::with_kernel(&model, k).expect("a TCN"),
                    &seq,
                )
            })
            .collect();
        for pair in outputs.windows(2) {
            let d = max_diff(&pair[0], &pair[1]);
            assert!(d < 1e-5, "the kernels differ by {d}");
        }
        assert!(StreamKernel::best().is_available());
        assert_eq!(
            TcnStreamer::new(&model).expect("a TCN").kernel(),
            StreamKernel::best()
        );
    }

    #[test]
    fn reading_the_weights_reads_every_weight_once() {
        let model = untrained(Architecture::Tcn(TcnConfig::new(2)), 5);
        let Network::Tcn(tcn) = &model.network else {
            unreachable!("a TCN config")
        };
        let mut weights: Vec<f32> = Vec::new();
        for block in &tcn.blocks {
            weights.extend(ConvWeights::of(&block.conv1).expect("conv").w);
            weights.extend(ConvWeights::of(&block.conv2).expect("conv").w);
            if let Some(d) = &block.downsample {
                weights.extend(pointwise(d).expect("1×1").w);
            }
        }
        weights.extend(linear(&tcn.head).expect("head").w);
        let expected: f64 = weights.iter().map(|&w| f64::from(w)).sum();
        let magnitude: f64 = weights.iter().map(|&w| f64::from(w.abs())).sum();
        for k in kernels() {
            let stream = TcnStreamer::with_kernel(&model, k).expect("a TCN");
            let got = f64::from(stream.read_weights());
            assert!(
                (got - expected).abs() <= 1e-5 * magnitude,
                "{}: {got} vs {expected}",
                k.name()
            );
            // Padded to whole vectors: at least four bytes a weight.
            assert!(stream.weight_bytes() >= 4 * weights.len(), "{}", k.name());
        }
    }

    #[test]
    fn streamer_checks_its_input_and_architecture() {
        let model = untrained(Architecture::Tcn(TcnConfig::new(2).with_target_half(2)), 1);
        let mut stream = TcnStreamer::new(&model).expect("a TCN");
        let err = stream.push(&[1.0]).expect_err("one value for two features");
        assert!(err.to_string().contains("1 values"), "{err}");
        assert_eq!(stream.steps(), 0, "a rejected sample is not a step");
        let probs = stream.push(&[1.0, 2.0]).expect("two features");
        assert_eq!(probs.len(), 5 * 3);
        for row in probs.chunks(3) {
            assert!((row.iter().sum::<f32>() - 1.0).abs() < 1e-5);
        }
        let tf = untrained(
            Architecture::Transformer(
                TransformerConfig::new(2)
                    .with_d_model(8)
                    .with_n_heads(2)
                    .with_d_ff(8)
                    .with_target_half(2),
            ),
            1,
        );
        assert!(TcnStreamer::new(&tf).is_err());
        assert!(ReferenceStreamer::new(&tf).is_err());
    }
}
