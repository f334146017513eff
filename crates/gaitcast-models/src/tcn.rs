//! The temporal convolutional network of the paper (Sec. IV-E), after pytorch-tcn.
//!
//! Three residual blocks, each two causal dilated 1-D convolutions (left padding `(k−1)·d`, so
//! the output at step `t` sees only inputs up to `t`), ReLU and dropout after each, a 1×1
//! convolution on the residual path where the channel count changes, and a ReLU after the sum.
//! A per-timestep head (a 1×1 convolution, computed as one matrix product over all steps) maps
//! the last block's channels to `(2N+1) × classes` logits: at every step the whole target window
//! at once. With kernel 5 and dilations 1, 2, 4 the receptive field
//! is `1 + 2·(k−1)·Σd = 57` samples, the paper's input window `M + 1`.
//!
//! Weight normalisation (`w = g · v / ‖v‖` per output channel, as in the original TCN) is
//! optional and off by default. Dropout masks come from the caller's seeded generator (see
//! [`crate::init`]), so training is reproducible.
//!
//! ```
//! use burn::prelude::*;
//! use gaitcast_models::tcn::TcnConfig;
//!
//! let device = Device::flex();
//! let tcn = TcnConfig::new(2).init_seeded(&device, 0)?;
//! assert_eq!(tcn.receptive_field(), 57);
//! let x = Tensor::<3>::zeros([1, 2, 100], &device); // [batch, features, time]
//! let logits = tcn.forward(x);
//! assert_eq!(logits.dims(), [1, 100, 121, 3]); // [batch, time, 2N+1, classes]
//! # Ok::<(), gaitcast_models::ModelError>(())
//! ```

use burn::module::Param;
use burn::nn::Linear;
use burn::nn::PaddingConfig1d;
use burn::nn::conv::{Conv1d, Conv1dConfig};
use burn::prelude::*;
use burn::tensor::activation::relu;
use burn::tensor::module::conv1d;
use burn::tensor::ops::ConvOptions;
use rand::SeedableRng;

use crate::error::{ModelError, Result};
use crate::init::{ModelRng, dropout, uniform_param};
use crate::net::SequenceNet;

/// Hyper-parameters of the [`Tcn`]. Defaults are the paper's.
#[derive(Config, Debug, PartialEq)]
pub struct TcnConfig {
    /// Number of input features (2 for the two thigh angles).
    pub n_features: usize,
    /// Output channels of each residual block.
    #[config(default = "vec![16, 32, 64]")]
    pub channels: Vec<usize>,
    /// Kernel size of every convolution.
    #[config(default = 5)]
    pub kernel_size: usize,
    /// Dilation of each residual block (one per entry of `channels`).
    #[config(default = "vec![1, 2, 4]")]
    pub dilations: Vec<usize>,
    /// Dropout probability after each convolution's activation, during training.
    #[config(default = 0.1)]
    pub dropout: f64,
    /// Weight normalisation of the dilated convolutions.
    #[config(default = false)]
    pub weight_norm: bool,
    /// N, the half-width of the target window: the head outputs 2N+1 offsets.
    #[config(default = 60)]
    pub target_half: usize,
    /// Number of classes (SA, LG, SD).
    #[config(default = 3)]
    pub n_classes: usize,
}

impl TcnConfig {
    /// Checks the hyper-parameters.
    pub fn check(&self) -> Result<()> {
        let bad = |m: String| Err(ModelError::Config(format!("tcn: {m}")));
        if self.n_features == 0 {
            return bad("needs at least one input feature".into());
        }
        if self.channels.is_empty() || self.channels.contains(&0) {
            return bad(format!(
                "channels must be a non-empty list of positive numbers, got {:?}",
                self.channels
            ));
        }
        if self.dilations.len() != self.channels.len() || self.dilations.contains(&0) {
            return bad(format!(
                "needs one positive dilation per block: {} blocks, dilations {:?}",
                self.channels.len(),
                self.dilations
            ));
        }
        if self.kernel_size == 0 {
            return bad("kernel size must be positive".into());
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return bad(format!("dropout must be in [0, 1), got {}", self.dropout));
        }
        if self.n_classes < 2 {
            return bad(format!("needs at least 2 classes, got {}", self.n_classes));
        }
        Ok(())
    }

    /// The receptive field `1 + 2·(k−1)·Σd`: the input window M + 1.
    pub fn receptive_field(&self) -> usize {
        1 + 2 * (self.kernel_size - 1) * self.dilations.iter().sum::<usize>()
    }

    /// Builds the network with parameters drawn from `rng` (Xavier-uniform convolution weights,
    /// PyTorch's default bias range), on `device`.
    pub fn init(&self, device: &Device, rng: &mut ModelRng) -> Result<Tcn> {
        self.check()?;
        let mut blocks = Vec::with_capacity(self.channels.len());
        let mut c_in = self.n_features;
        for (&c_out, &d) in self.channels.iter().zip(&self.dilations) {
            let conv1 = CausalConv::new(
                c_in,
                c_out,
                self.kernel_size,
                d,
                self.weight_norm,
                device,
                rng,
            );
            let conv2 = CausalConv::new(
                c_out,
                c_out,
                self.kernel_size,
                d,
                self.weight_norm,
                device,
                rng,
            );
            let downsample = (c_in != c_out).then(|| conv(c_in, c_out, 1, 1, 0, device, rng));
            blocks.push(TemporalBlock {
                conv1,
                conv2,
                downsample,
                dropout: self.dropout,
            });
            c_in = c_out;
        }
        let window = 2 * self.target_half + 1;
        let head = linear(c_in, window * self.n_classes, device, rng);
        Ok(Tcn {
            blocks,
            head,
            target_half: self.target_half,
            n_classes: self.n_classes,
            receptive_field: self.receptive_field(),
        })
    }

    /// [`init`](Self::init) with a generator seeded by `seed`.
    pub fn init_seeded(&self, device: &Device, seed: u64) -> Result<Tcn> {
        self.init(device, &mut ModelRng::seed_from_u64(seed))
    }
}

/// A convolution with explicit, seeded parameters and `left` zeros of causal padding.
fn conv(
    c_in: usize,
    c_out: usize,
    kernel: usize,
    dilation: usize,
    left: usize,
    device: &Device,
    rng: &mut ModelRng,
) -> Conv1d {
    // Xavier-uniform weights (pytorch-tcn's default), biases in ±1/√fan_in (PyTorch's default).
    let fan_in = c_in * kernel;
    let fan_out = c_out * kernel;
    let w_bound = (6.0 / (fan_in + fan_out) as f64).sqrt();
    let b_bound = 1.0 / (fan_in as f64).sqrt();
    let config = Conv1dConfig::new(c_in, c_out, kernel)
        .with_dilation(dilation)
        .with_padding(PaddingConfig1d::Explicit(left, 0));
    Conv1d {
        weight: uniform_param([c_out, c_in, kernel], w_bound, rng, device),
        bias: Some(uniform_param([c_out], b_bound, rng, device)),
        stride: 1,
        kernel_size: kernel,
        dilation,
        groups: 1,
        padding: config.padding,
    }
}

/// The per-step head: weights `[c_in, outputs]` (burn's `Linear` layout), initialised like a
/// 1×1 convolution.
fn linear(c_in: usize, c_out: usize, device: &Device, rng: &mut ModelRng) -> Linear {
    let w_bound = (6.0 / (c_in + c_out) as f64).sqrt();
    let b_bound = 1.0 / (c_in as f64).sqrt();
    Linear {
        weight: uniform_param([c_in, c_out], w_bound, rng, device),
        bias: Some(uniform_param([c_out], b_bound, rng, device)),
    }
}

/// A causal dilated convolution: `(k−1)·d` zeros on the left, none on the right, so the output
/// has the input's length and step `t` depends on inputs `t − (k−1)·d ..= t` only.
#[derive(Module, Debug)]
pub struct CausalConv {
    /// The convolution; with weight normalisation its `weight` is the direction `v`.
    pub conv: Conv1d,
    /// Weight-normalisation magnitude `g`, one per output channel (`None`: plain weights).
    pub weight_g: Option<Param<Tensor<1>>>,
}

impl CausalConv {
    fn new(
        c_in: usize,
        c_out: usize,
        kernel: usize,
        dilation: usize,
        weight_norm: bool,
        device: &Device,
        rng: &mut ModelRng,
    ) -> Self {
        let conv = conv(
            c_in,
            c_out,
            kernel,
            dilation,
            (kernel - 1) * dilation,
            device,
            rng,
        );
        // g starts at ‖v‖, so the effective weight starts equal to v (PyTorch's weight_norm).
        let weight_g =
            weight_norm.then(|| Param::from_tensor(weight_norms(conv.weight.val()).detach()));
        Self { conv, weight_g }
    }

    /// The weight the convolution applies, `[c_out, c_in, k]`: `g · v / ‖v‖` with weight
    /// normalisation, `v` without.
    pub fn effective_weight(&self) -> Tensor<3> {
        let v = self.conv.weight.val();
        match &self.weight_g {
            None => v,
            Some(g) => {
                let [c_out, _, _] = v.dims();
                let scale = (g.val() / weight_norms(v.clone())).reshape([c_out, 1, 1]);
                v * scale
            }
        }
    }

    /// `[batch, c_in, time]` → `[batch, c_out, time]`.
    pub fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        if self.weight_g.is_none() {
            return self.conv.forward(x);
        }
        let left = (self.conv.kernel_size - 1) * self.conv.dilation;
        let options = ConvOptions::new_with_padding([1], [(left, 0)], [self.conv.dilation], 1);
        conv1d(
            x,
            self.effective_weight(),
            self.conv.bias.as_ref().map(|b| b.val()),
            options,
        )
    }

    pub fn dilation(&self) -> usize {
        self.conv.dilation
    }

    pub fn kernel_size(&self) -> usize {
        self.conv.kernel_size
    }
}

/// L2 norm of each output channel's filter: `[c_out, c_in, k]` → `[c_out]`.
fn weight_norms(v: Tensor<3>) -> Tensor<1> {
    let [c_out, _, _] = v.dims();
    (v.clone() * v)
        .sum_dim(2)
        .sum_dim(1)
        .sqrt()
        .reshape([c_out])
}

/// One residual block: two causal convolutions with ReLU and dropout, a 1×1 convolution on the
/// residual path when the channel count changes, and a ReLU after the sum.
#[derive(Module, Debug)]
pub struct TemporalBlock {
    pub conv1: CausalConv,
    pub conv2: CausalConv,
    pub downsample: Option<Conv1d>,
    pub dropout: f64,
}

impl TemporalBlock {
    /// `[batch, c_in, time]` → `[batch, c_out, time]`; dropout only when `rng` is given.
    pub fn forward(&self, x: Tensor<3>, mut rng: Option<&mut ModelRng>) -> Tensor<3> {
        let h = relu(self.conv1.forward(x.clone()));
        let h = dropout(h, self.dropout, rng.as_deref_mut());
        let h = relu(self.conv2.forward(h));
        let h = dropout(h, self.dropout, rng);
        let residual = match &self.downsample {
            Some(down) => down.forward(x),
            None => x,
        };
        relu(h + residual)
    }
}

/// The TCN: residual blocks and a per-timestep head over the target window.
#[derive(Module, Debug)]
pub struct Tcn {
    pub blocks: Vec<TemporalBlock>,
    /// Per-step head, last block's channels → `(2N+1) · classes` (a 1×1 convolution).
    pub head: Linear,
    pub target_half: usize,
    pub n_classes: usize,
    pub receptive_field: usize,
}

impl Tcn {
    /// Logits of the whole target window at every step.
    ///
    /// - input: `[batch, features, time]`, normalised features;
    /// - output: `[batch, time, 2N+1, classes]`: `out[b, t, i, c]` is the logit of class `c`
    ///   for step `t + (i − N)`, computed from inputs `..= t` only. Steps before the first
    ///   input see zeros (causal padding).
    pub fn forward(&self, x: Tensor<3>) -> Tensor<4> {
        self.forward_with(x, None)
    }

    /// [`forward`](Self::forward), with dropout drawn from `rng` when it is given (training).
    pub fn forward_with(&self, x: Tensor<3>, rng: Option<&mut ModelRng>) -> Tensor<4> {
        self.forward_from(x, 0, rng)
    }

    /// The blocks over all steps, the head over steps `skip..` only.
    fn forward_from(&self, x: Tensor<3>, skip: usize, mut rng: Option<&mut ModelRng>) -> Tensor<4> {
        let [batch, _, time] = x.dims();
        let mut h = x;
        for block in &self.blocks {
            h = block.forward(h, rng.as_deref_mut());
        }
        let skip = skip.min(time);
        let steps = time - skip;
        let [_, channels, _] = h.dims();
        if skip > 0 {
            h = h.narrow(2, skip, steps);
        }
        // Channels last, all steps as rows of one matrix: the head is one matrix product (much
        // faster on burn-flex than a 1×1 convolution, backward included), and the logits come
        // out with the classes contiguous.
        let rows: Tensor<2> = h.swap_dims(1, 2).reshape([batch * steps, channels]);
        self.head
            .forward(rows)
            .reshape([batch, steps, self.window_len(), self.n_classes])
    }

    /// Number of trainable scalars.
    pub fn parameter_count(&self) -> usize {
        self.num_params()
    }

    /// Samples an output depends on: `1 + 2·(k−1)·Σd` (57 by default).
    pub fn receptive_field(&self) -> usize {
        self.receptive_field
    }

    /// 2N + 1.
    pub fn window_len(&self) -> usize {
        2 * self.target_half + 1
    }
}

impl SequenceNet for Tcn {
    fn forward_tail(&self, x: Tensor<3>, skip: usize, rng: Option<&mut ModelRng>) -> Tensor<4> {
        self.forward_from(x, skip, rng)
    }

    fn input_window(&self) -> usize {
        self.receptive_field
    }

    fn target_half(&self) -> usize {
        self.target_half
    }

    fn n_classes(&self) -> usize {
        self.n_classes
    }

    fn chunk_len(&self) -> usize {
        // The TCN's activations are small; a long sequence fits in one pass.
        1 << 16
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn device() -> Device {
        Device::flex()
    }

    fn small_config() -> TcnConfig {
        TcnConfig::new(2).with_target_half(3)
    }

    fn input(values: &[f32], features: usize, device: &Device) -> Tensor<3> {
        let time = values.len() / features;
        Tensor::from_data(
            TensorData::new(values.to_vec(), [1, features, time]),
            device,
        )
    }

    fn ramp(n: usize, features: usize) -> Vec<f32> {
        (0..n * features)
            .map(|i| ((i as f32) * 0.37).sin() + 0.1 * (i % 7) as f32)
            .collect()
    }

    fn to_vec(t: Tensor<4>) -> Vec<f32> {
        t.into_data().try_to_vec::<f32>().expect("f32 output")
    }

    /// Output at (offset i, class c, step t) of a [1, T, W, C] tensor.
    fn at(v: &[f32], dims: [usize; 4], i: usize, c: usize, t: usize) -> f32 {
        v[(t * dims[2] + i) * dims[3] + c]
    }

    #[test]
    fn default_parameter_count_and_receptive_field() {
        let cfg = TcnConfig::new(2);
        let tcn = cfg.init_seeded(&device(), 0).expect("valid config");
        assert_eq!(cfg.receptive_field(), 57);
        assert_eq!(tcn.receptive_field(), 57);
        // Blocks (conv1 + conv2 + 1×1 residual):
        //   (2·16·5+16) + (16·16·5+16) + (2·16+16) = 1520,
        //   (16·32·5+32) + (32·32·5+32) + (16·32+32) = 8288,
        //   (32·64·5+64) + (64·64·5+64) + (32·64+64) = 32960;
        // head: 64·363 + 363 = 23595.
        assert_eq!(tcn.parameter_count(), 1520 + 8288 + 32960 + 23595);
        assert_eq!(tcn.parameter_count(), 66_363);
        let wn = cfg
            .with_weight_norm(true)
            .init_seeded(&device(), 0)
            .expect("valid");
        // One magnitude per output channel of each dilated convolution.
        assert_eq!(wn.parameter_count(), 66_363 + 2 * (16 + 32 + 64));
    }

    #[test]
    fn output_shape_and_config_checks() {
        let tcn = small_config().init_seeded(&device(), 1).expect("valid");
        let out = tcn.forward(input(&ramp(40, 2), 2, &device()));
        assert_eq!(out.dims(), [1, 40, 7, 3]);
        assert_eq!(
            tcn.forward_tail(input(&ramp(40, 2), 2, &device()), 15, None)
                .dims(),
            [1, 25, 7, 3]
        );
        assert!(
            TcnConfig::new(2)
                .with_dilations(vec![1, 2])
                .check()
                .is_err()
        );
        assert!(TcnConfig::new(0).check().is_err());
        assert!(TcnConfig::new(2).with_dropout(1.0).check().is_err());
    }

    #[test]
    fn causal_changing_input_at_t_leaves_earlier_outputs_unchanged() {
        for weight_norm in [false, true] {
            let tcn = small_config()
                .with_weight_norm(weight_norm)
                .init_seeded(&device(), 2)
                .expect("valid");
            let n = 120;
            let base = ramp(n, 2);
            let t0 = 70;
            let mut changed = base.clone();
            // Feature-major [1, 2, n]: change both features from t0 on.
            for f in 0..2 {
                for t in t0..n {
                    changed[f * n + t] += 3.0;
                }
            }
            let a = to_vec(tcn.forward(input(&base, 2, &device())));
            let b = to_vec(tcn.forward(input(&changed, 2, &device())));
            let dims = [1, n, 7, 3];
            for t in 0..n {
                let diff = (0..7)
                    .flat_map(|i| (0..3).map(move |c| (i, c)))
                    .map(|(i, c)| (at(&a, dims, i, c, t) - at(&b, dims, i, c, t)).abs())
                    .fold(0.0f32, f32::max);
                if t < t0 {
                    assert_eq!(diff, 0.0, "output at {t} changed by an input at {t0}");
                } else if t == t0 {
                    assert!(diff > 0.0, "output at {t0} ignores its own input");
                }
            }
        }
    }

    #[test]
    fn receptive_field_is_57_samples() {
        let tcn = TcnConfig::new(1)
            .with_target_half(2)
            .init_seeded(&device(), 3)
            .expect("valid");
        let n = 160;
        let t = 130;
        let base = ramp(n, 1);
        let out = |x: &[f32]| to_vec(tcn.forward(input(x, 1, &device())));
        let reference = out(&base);
        let dims = [1, n, 5, 3];
        let changed_at = |s: usize| {
            let mut x = base.clone();
            x[s] += 5.0;
            let o = out(&x);
            (0..5).any(|i| (0..3).any(|c| at(&o, dims, i, c, t) != at(&reference, dims, i, c, t)))
        };
        assert!(
            changed_at(t - 56),
            "output at t must depend on input t − 56"
        );
        assert!(
            !changed_at(t - 57),
            "output at t must not depend on input t − 57"
        );
        assert!(changed_at(t));
    }

    #[test]
    fn same_seed_same_network() {
        let a = small_config().init_seeded(&device(), 9).expect("valid");
        let b = small_config().init_seeded(&device(), 9).expect("valid");
        let c = small_config().init_seeded(&device(), 10).expect("valid");
        let x = input(&ramp(30, 2), 2, &device());
        let (va, vb, vc) = (
            to_vec(a.forward(x.clone())),
            to_vec(b.forward(x.clone())),
            to_vec(c.forward(x)),
        );
        assert_eq!(va, vb);
        assert_ne!(va, vc);
    }
}
