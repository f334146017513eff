//! The LibTorch backend (feature `tch`), on libtorch's CPU device: the networks compute what
//! they compute on burn-flex, a TCN trains on it through burn's autodiff and follows the same
//! training on burn-flex, and the trained model goes through the normal artifact path (saved,
//! loaded back on LibTorch and on burn-flex).
//!
//! Built only with the feature (`required-features` in the crate's Cargo.toml), so the default
//! `cargo test --workspace` never links libtorch. `bench/tch.sh` builds and runs it:
//!
//! ```text
//! export LIBTORCH_USE_PYTORCH=1 LD_LIBRARY_PATH="$(python3 -c 'import torch, os; print(os.path.dirname(torch.__file__))')/lib"
//! cargo test --workspace --features gaitcast-models/tch --test tch
//! ```
//!
//! The installed torch wheel may be a CUDA build; everything here asks for the CPU device only,
//! so it runs on a machine without a GPU.

use burn::module::Module;
use gaitcast_data::Sequence;
use gaitcast_data::synth::{SynthConfig, generate};
use gaitcast_models::init::ModelRng;
use gaitcast_models::{
    Architecture, ComputeDevice, Network, TcnConfig, TrainConfig, TrainKernel, TrainedModel,
    Training, TransformerConfig,
};
use rand::SeedableRng;

fn features() -> Vec<String> {
    vec![
        "left_thigh_angle".to_string(),
        "right_thigh_angle".to_string(),
    ]
}

/// The largest absolute difference of two equally long slices.
fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len(), "outputs differ in length");
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

/// Whether every parameter of `network` lives on `device`.
fn lives_on(network: &Network, device: &burn::prelude::Device) -> bool {
    let devices = match network {
        Network::Tcn(n) => n.devices(),
        Network::Transformer(n) => n.devices(),
    };
    !devices.is_empty() && devices.iter().all(|d| d == device)
}

#[test]
fn networks_on_libtorch_cpu_compute_what_they_compute_on_burn_flex() {
    let flex = ComputeDevice::Flex.device();
    let torch = ComputeDevice::LibTorchCpu
        .try_device()
        .expect("this build has the tch feature");
    assert_ne!(flex, torch);
    // Normalised inputs [feature][t]: two phase-shifted oscillations with a drift, 300 samples
    // (longer than the receptive field, so the causal history matters).
    let x: Vec<Vec<f32>> = (0..2)
        .map(|f| {
            (0..300)
                .map(|t| (t as f32 * 0.17 + f as f32 * 2.0).sin() + t as f32 * 1e-3)
                .collect()
        })
        .collect();
    let archs = [
        Architecture::Tcn(TcnConfig::new(2)),
        Architecture::Transformer(
            TransformerConfig::new(2)
                .with_d_model(16)
                .with_n_heads(2)
                .with_d_ff(32)
                .with_encoder_layers(1)
                .with_decoder_layers(1)
                .with_target_half(5),
        ),
    ];
    for arch in archs {
        // One seed, two devices: the parameters are drawn on the host from the seeded
        // generator, so both networks hold the same weights.
        let on_flex = arch
            .init(&flex, &mut ModelRng::seed_from_u64(3))
            .expect("init on burn-flex");
        let on_torch = arch
            .init(&torch, &mut ModelRng::seed_from_u64(3))
            .expect("init on LibTorch");
        assert!(
            lives_on(&on_torch, &torch),
            "{} not on LibTorch",
            arch.name()
        );
        let p_flex = on_flex.predict_normalized(&x, &flex).expect("burn-flex");
        let p_torch = on_torch.predict_normalized(&x, &torch).expect("LibTorch");
        let window = 2 * arch.target_half() + 1;
        assert_eq!(p_torch.len(), 300 * window * 3);
        // Not a degenerate output: the probabilities move along the sequence.
        let spread = p_torch
            .iter()
            .step_by(window * 3)
            .fold((f32::MAX, f32::MIN), |(lo, hi), &p| (lo.min(p), hi.max(p)));
        assert!(spread.1 - spread.0 > 1e-4, "{}: flat output", arch.name());
        let diff = max_abs_diff(&p_flex, &p_torch);
        assert!(
            diff < 1e-5,
            "{}: LibTorch and burn-flex probabilities differ by {diff}",
            arch.name()
        );
    }
}

/// The synthetic protocol's first two users: u02 trains, u01's first sequence is scored.
fn data() -> (Vec<Sequence>, Vec<Sequence>) {
    let seqs = generate(&SynthConfig {
        users: 2,
        seed: 0,
        rate_hz: 30.0,
    })
    .expect("synthetic data");
    seqs.into_iter().partition(|s| s.user.as_str() == "u02")
}

#[test]
fn a_tcn_trains_on_libtorch_as_on_burn_flex_and_its_model_saves_and_loads() {
    let (fit, held_out) = data();
    let fit: Vec<&Sequence> = fit.iter().collect();
    let scored = &held_out[0];
    let arch = Architecture::Tcn(TcnConfig::new(2));
    // Three epochs of three steps of 8 crops × (56 + 128) samples, no validation (the last
    // epoch's weights come back); dropout, crops and shuffles from the seed.
    let cfg = TrainConfig::new()
        .with_max_epochs(3)
        .with_patience(3)
        .with_max_steps_per_epoch(Some(3))
        .with_batch_size(8)
        .with_crop_len(128)
        .with_lr(3e-3)
        .with_seed(5);
    let on_torch_cfg = cfg.clone().with_device(ComputeDevice::LibTorchCpu);
    // The fused kernel is burn-flex's own; on LibTorch the TCN trains through burn's autodiff.
    assert_eq!(on_torch_cfg.effective_kernel(), TrainKernel::Burn);
    let on_torch = Training::new(&arch, &features(), &fit, &[], &on_torch_cfg)
        .run()
        .expect("trains on LibTorch");
    let on_flex = Training::new(
        &arch,
        &features(),
        &fit,
        &[],
        &cfg.clone().with_kernel(Some(TrainKernel::Burn)),
    )
    .run()
    .expect("trains on burn-flex");

    let torch = ComputeDevice::LibTorchCpu.device();
    assert_eq!(on_torch.model.device(), &torch);
    assert!(lives_on(&on_torch.model.network, &torch));
    let losses: Vec<f64> = on_torch.log.epochs.iter().map(|e| e.train_loss).collect();
    let flex_losses: Vec<f64> = on_flex.log.epochs.iter().map(|e| e.train_loss).collect();
    eprintln!("train loss per epoch: LibTorch {losses:?}, burn-flex {flex_losses:?}");
    assert_eq!(losses.len(), 3);
    assert!(losses.iter().all(|l| l.is_finite()), "{losses:?}");
    assert!(
        losses[2] < losses[0],
        "the training loss did not decrease: {losses:?}"
    );
    assert!(on_torch.log.epochs.iter().all(|e| e.steps == 3));
    // Same data, masks and arithmetic: the two backends' trainings agree up to float rounding.
    for (t, f) in losses.iter().zip(&flex_losses) {
        assert!(
            (t - f).abs() < 1e-4 * f.abs().max(1.0),
            "{losses:?} vs {flex_losses:?}"
        );
    }
    let p_torch = on_torch.model.predict_sequence(scored).expect("predicts");
    let p_flex = on_flex.model.predict_sequence(scored).expect("predicts");
    let diff = max_abs_diff(&p_torch, &p_flex);
    eprintln!("trained models' probabilities, LibTorch vs burn-flex: max |diff| {diff:e}");
    assert!(
        diff < 1e-3,
        "LibTorch and burn-flex trainings ended {diff} apart"
    );

    // The normal artifact path: save, load back on LibTorch and on burn-flex.
    let dir = tempfile::tempdir().expect("temp dir");
    on_torch.model.save(dir.path()).expect("saves");
    let config = std::fs::read_to_string(dir.path().join("config.json")).expect("config.json");
    assert!(config.contains("\"lib-torch-cpu\""), "{config}");
    let back_on_torch =
        TrainedModel::load_on(dir.path(), ComputeDevice::LibTorchCpu).expect("loads on LibTorch");
    let back_on_flex = TrainedModel::load(dir.path()).expect("loads on burn-flex");
    assert!(lives_on(&back_on_torch.network, &torch));
    assert_eq!(back_on_torch.meta, on_torch.model.meta);
    assert_eq!(back_on_flex.meta, on_torch.model.meta);
    // The weights round-trip exactly; the two backends' forwards differ by rounding only.
    let p_back_torch = back_on_torch.predict_sequence(scored).expect("predicts");
    assert_eq!(p_back_torch, p_torch);
    let p_back_flex = back_on_flex.predict_sequence(scored).expect("predicts");
    let diff = max_abs_diff(&p_back_flex, &p_torch);
    assert!(
        diff < 1e-5,
        "loaded on burn-flex: {diff} from LibTorch's forward"
    );
}
