//! Forward + backward of the TCN's layer shapes in one training step (batch 32 × 568 steps, 64
//! channels) in the layouts considered for it, each against burn-nn's `Conv1d` measured in the
//! same run: hand-made shift + matrix-product forms, the 1×1 head as a convolution or as one
//! matrix product, and channels-last activations with one GEMM per layer.
//!
//! ```text
//! cargo bench --workspace --bench conv               # the bench profile (release, cold build)
//! cargo bench --workspace --bench conv --profile dev # the profile `gaitcast run` trains in
//! ```
//!
//! This is where `Tcn::head` being a `Linear` over rows comes from (on burn-flex the 1×1 head
//! as a convolution costs several times the single channels-last matrix product). The `RATIO`
//! lines give each form's median over burn's `Conv1d` k5 (or the 1×1 head convolution for the
//! head forms). Nothing here is asserted.

use std::time::{Duration, Instant};

use burn::nn::PaddingConfig1d;
use burn::nn::conv::Conv1dConfig;
use burn::prelude::*;
use burn::tensor::activation::relu;
use criterion::{Criterion, SamplingMode};
use gaitcast_models::init::{ModelRng, uniform_tensor};
use rand::SeedableRng;

const B: usize = 32;
const C: usize = 64;
const T: usize = 568;
const K: usize = 5;
const D: usize = 4;
const HEAD: usize = 363;

/// A layer form: forward, then backward through `sum(y · y.detach())`.
type Form<'a> = (&'static str, Box<dyn Fn() -> Tensor<3> + 'a>);

fn step(f: &dyn Fn() -> Tensor<3>) {
    let y = f();
    let w = y.clone().detach();
    let g = (y * w).sum().backward();
    std::hint::black_box(g);
}

fn forms(device: &Device) -> Vec<Form<'static>> {
    let mut rng = ModelRng::seed_from_u64(0);
    let x = uniform_tensor([B, C, T], 1.0, &mut rng, device).require_grad();
    let conv = Conv1dConfig::new(C, C, K)
        .with_dilation(D)
        .with_padding(PaddingConfig1d::Explicit((K - 1) * D, 0))
        .init(device);
    let w = uniform_tensor([C, C * K], 0.1, &mut rng, device).require_grad();
    let head = Conv1dConfig::new(C, HEAD, 1).init(device);
    let wh = uniform_tensor([HEAD, C], 0.1, &mut rng, device).require_grad();
    let xcl = uniform_tensor([B, T, C], 1.0, &mut rng, device).require_grad();
    let wcl = uniform_tensor([C * K, C], 0.1, &mut rng, device).require_grad();
    let whcl = uniform_tensor([C, HEAD], 0.1, &mut rng, device).require_grad();
    let (x1, x2, x3, x4) = (x.clone(), x.clone(), x.clone(), x.clone());
    let xcl2 = xcl.clone();
    vec![
        (
            "burn_conv1d_k5",
            Box::new(move || conv.forward(x1.clone())) as Box<dyn Fn() -> Tensor<3>>,
        ),
        (
            "shift_matmul_k5",
            Box::new(move || {
                let padded = x2.clone().pad(
                    [(0, 0), (0, 0), ((K - 1) * D, 0)],
                    burn::tensor::ops::PadMode::Constant(0.0),
                );
                let taps: Vec<Tensor<3>> =
                    (0..K).map(|j| padded.clone().narrow(2, j * D, T)).collect();
                w.clone().unsqueeze::<3>().matmul(Tensor::cat(taps, 1))
            }),
        ),
        (
            "burn_conv1d_1x1_head",
            Box::new(move || head.forward(x3.clone())),
        ),
        (
            "matmul_head",
            Box::new(move || wh.clone().unsqueeze::<3>().matmul(x4.clone())),
        ),
        ("relu", Box::new(move || relu(x.clone()))),
        (
            "channels_last_shift_gemm_k5",
            Box::new(move || {
                let padded = xcl.clone().pad(
                    [(0, 0), ((K - 1) * D, 0), (0, 0)],
                    burn::tensor::ops::PadMode::Constant(0.0),
                );
                let taps: Vec<Tensor<3>> =
                    (0..K).map(|j| padded.clone().narrow(1, j * D, T)).collect();
                let cat: Tensor<2> = Tensor::cat(taps, 2).reshape([B * T, C * K]);
                cat.matmul(wcl.clone()).reshape([B, T, C])
            }),
        ),
        (
            "channels_last_head_gemm",
            Box::new(move || {
                let h: Tensor<2> = xcl2.clone().reshape([B * T, C]);
                h.matmul(whcl.clone()).reshape([B, T, HEAD])
            }),
        ),
    ]
}

fn median_ms(f: &dyn Fn() -> Tensor<3>) -> f64 {
    step(f);
    let mut v: Vec<f64> = (0..5)
        .map(|_| {
            let t = Instant::now();
            step(f);
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    v.sort_by(f64::total_cmp);
    v[2]
}

fn main() {
    let device = Device::flex().autodiff();
    let forms = forms(&device);
    let mut c = Criterion::default()
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3))
        .configure_from_args();
    {
        let mut group = c.benchmark_group("tcn_layer_forward_backward");
        group.sampling_mode(SamplingMode::Flat).sample_size(10);
        for (name, f) in &forms {
            group.bench_function(*name, |b| b.iter(|| step(f.as_ref())));
        }
        group.finish();
    }
    c.final_summary();
    let times: Vec<(&str, f64)> = forms
        .iter()
        .map(|(n, f)| (*n, median_ms(f.as_ref())))
        .collect();
    let of = |name: &str| times.iter().find(|t| t.0 == name).map_or(f64::NAN, |t| t.1);
    let (conv, head) = (of("burn_conv1d_k5"), of("burn_conv1d_1x1_head"));
    for (name, ms) in &times {
        let base = if name.contains("head") {
            ("burn_conv1d_1x1_head", head)
        } else {
            ("burn_conv1d_k5", conv)
        };
        println!(
            "RATIO {name}: {ms:.1} ms forward + backward (median of 5), {:.2}× {}",
            ms / base.1,
            base.0
        );
    }
}
