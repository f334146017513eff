//! The fused step against burn's autodiff: forward, every parameter's gradient, one AdamW step,
//! and reproducibility of a whole training.

use burn::optim::{AdamWConfig, GradientsParams};
use burn::prelude::*;
use rand::{Rng, SeedableRng};

use super::*;
use crate::init::ModelRng;
use crate::loss::window_cross_entropy;
use crate::net::SequenceNet;
use crate::tcn::TcnConfig;
use crate::testutil::max_diff;

/// A small TCN with every kind of block: channel changes (1×1 residual) and not.
fn config(weight_norm: bool) -> TcnConfig {
    TcnConfig::new(2)
        .with_channels(vec![4, 6, 6])
        .with_kernel_size(3)
        .with_dilations(vec![1, 2, 3])
        .with_target_half(2)
        .with_dropout(0.2)
        .with_weight_norm(weight_norm)
}

struct Case {
    x: Vec<f32>,
    targets: Vec<i8>,
    size: usize,
    time: usize,
    skip: usize,
}

fn case(net: &Tcn, seed: u64, skip: usize) -> Case {
    case_sized(net, seed, skip, 3, 29)
}

fn case_sized(net: &Tcn, seed: u64, skip: usize, size: usize, time: usize) -> Case {
    let mut rng = ModelRng::seed_from_u64(seed);
    let w = net.window_len();
    let x = (0..size * 2 * time)
        .map(|_| rng.random_range(-2.0f32..2.0))
        .collect();
    let targets = (0..size * (time - skip) * w)
        .map(|_| rng.random_range(-1i8..3))
        .collect();
    Case {
        x,
        targets,
        size,
        time,
        skip,
    }
}

/// Largest |a − b| relative to the largest |b| (absolute below 1e-3).
fn rel_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(1e-3f32, |m, v| m.max(v.abs()));
    max_diff(a, b) / scale
}

fn burn_grads(net: &Tcn, c: &Case, dropout_seed: u64) -> (f64, Vec<(String, Vec<f32>)>) {
    let device = Device::flex().autodiff();
    let net = net.clone().train().fork(&device);
    let x = Tensor::<3>::from_data(TensorData::new(c.x.clone(), [c.size, 2, c.time]), &device);
    let mut rng = ModelRng::seed_from_u64(dropout_seed);
    let logits = net.forward_tail(x, c.skip, Some(&mut rng));
    let dims = logits.dims();
    let z = logits.clone().into_data().try_to_vec::<f32>().expect("f32");
    let loss = window_cross_entropy(&z, &c.targets, net.n_classes, true);
    let g = Tensor::<4>::from_data(
        TensorData::new(loss.grad.clone().expect("grad"), dims),
        &device,
    );
    let grads = (logits * g).sum().backward();
    let read = |t: Tensor<1>| t.into_data().try_to_vec::<f32>().expect("f32");
    let mut out = Vec::new();
    for (i, b) in net.blocks.iter().enumerate() {
        for (name, conv) in [("conv1", &b.conv1), ("conv2", &b.conv2)] {
            let w = conv.conv.weight.val().grad(&grads).expect("tracked");
            out.push((format!("blocks.{i}.{name}.weight"), read(w.flatten(0, 2))));
            let bias = conv.conv.bias.as_ref().expect("bias").val();
            out.push((
                format!("blocks.{i}.{name}.bias"),
                read(bias.grad(&grads).expect("tracked")),
            ));
            if let Some(g) = &conv.weight_g {
                out.push((
                    format!("blocks.{i}.{name}.g"),
                    read(g.val().grad(&grads).expect("tracked")),
                ));
            }
        }
        if let Some(d) = &b.downsample {
            let w = d.weight.val().grad(&grads).expect("tracked");
            out.push((format!("blocks.{i}.down.weight"), read(w.flatten(0, 2))));
            let bias = d.bias.as_ref().expect("bias").val();
            out.push((
                format!("blocks.{i}.down.bias"),
                read(bias.grad(&grads).expect("tracked")),
            ));
        }
    }
    let hw = net.head.weight.val().grad(&grads).expect("tracked");
    out.push(("head.weight".into(), read(hw.flatten(0, 1))));
    let hb = net
        .head
        .bias
        .as_ref()
        .expect("bias")
        .val()
        .grad(&grads)
        .expect("tracked");
    out.push(("head.bias".into(), read(hb)));
    (loss.mean(), out)
}

/// Runs one fused loss-and-gradient pass of `net` on `c` with dropout drawn from `seed` and
/// asserts that the loss (within 1e-5) and every parameter's gradient (within 1e-4 relative,
/// none of burn's all zero) equal burn's autodiff with the same masks; returns the fused
/// network, its loss sum and its gradients for further checks.
fn grads_equal_burns(
    net: &Tcn,
    c: &Case,
    seed: u64,
    what: &str,
) -> (FastTcn, f64, Vec<(String, Vec<f32>)>) {
    let (want_loss, want) = burn_grads(net, c, seed);
    let mut fast = FastTcn::new(net, AdamW::new(0.0, None));
    let mut rng = ModelRng::seed_from_u64(seed);
    let (sum, count) =
        fast.loss_and_grads(&c.x, &c.targets, c.size, c.time, c.skip, Some(&mut rng));
    let got_loss = sum / count as f64;
    assert!(
        (got_loss - want_loss).abs() < 1e-5,
        "{what}: loss {got_loss} vs {want_loss}"
    );
    let got = fast.burn_layout_grads();
    assert_eq!(got.len(), want.len(), "one gradient per parameter");
    for ((name, g), (wname, w)) in got.iter().zip(&want) {
        assert_eq!(name, wname);
        assert!(
            w.iter().any(|&v| v != 0.0),
            "{what}, {name}: burn's gradient is all zero"
        );
        let d = rel_diff(g, w);
        assert!(d < 1e-4, "{what}, {name}: off by {d} (relative)");
    }
    (fast, sum, got)
}

#[test]
fn forward_equals_burns_forward() {
    for wn in [false, true] {
        let net = config(wn).init_seeded(&Device::flex(), 1).expect("valid");
        for skip in [0, 7] {
            let c = case(&net, 2, skip);
            let x = Tensor::<3>::from_data(
                TensorData::new(c.x.clone(), [c.size, 2, c.time]),
                &Device::flex(),
            );
            let want = net
                .forward_tail(x, skip, None)
                .into_data()
                .try_to_vec::<f32>()
                .expect("f32");
            let mut fast = FastTcn::new(&net, AdamW::new(0.0, None));
            let got = fast.logits(&c.x, c.size, c.time, skip);
            let d = rel_diff(&got, &want);
            assert!(
                d < 1e-5,
                "weight norm {wn}, skip {skip}: logits differ by {d}"
            );
        }
    }
}

#[test]
fn every_gradient_equals_burns_autodiff_with_the_same_dropout() {
    for wn in [false, true] {
        let net = config(wn).init_seeded(&Device::flex(), 3).expect("valid");
        for skip in [0, 5] {
            let c = case(&net, 4, skip);
            grads_equal_burns(&net, &c, 9, &format!("weight norm {wn}, skip {skip}"));
        }
    }
}

/// The default widths (16/32/64 channels, kernel 5, dilations 1/2/4) run the vector kernels'
/// full 6 × 16 tiles, and more crops than the head has row groups; a head of 63 outputs is
/// padded to 64 columns.
#[test]
fn every_gradient_equals_burns_at_the_default_widths() {
    let net = TcnConfig::new(2)
        .with_target_half(10)
        .init_seeded(&Device::flex(), 8)
        .expect("valid");
    let c = case_sized(&net, 12, 20, 10, 90);
    let (mut fast, sum, got) = grads_equal_burns(&net, &c, 13, "default widths");
    // The same step again gives the same bits (buffers reused across steps start clean).
    let mut rng = ModelRng::seed_from_u64(13);
    let again = fast.loss_and_grads(&c.x, &c.targets, c.size, c.time, c.skip, Some(&mut rng));
    assert_eq!(again.0.to_bits(), sum.to_bits());
    assert_eq!(fast.burn_layout_grads(), got);
}

/// A batch large enough to be split across threads (16 crops of 90 steps, 64 channels: past
/// the kernels' one-thread threshold): each thread draws its crops' dropout words from its own
/// position in the generator's stream, and the masks are still burn's, layer after layer.
#[test]
fn the_masks_are_burns_when_the_crops_are_split_across_threads() {
    let net = TcnConfig::new(2)
        .with_target_half(4)
        .with_dropout(0.3)
        .init_seeded(&Device::flex(), 21)
        .expect("valid");
    let c = case_sized(&net, 22, 10, 16, 90);
    grads_equal_burns(&net, &c, 23, "16 crops split across threads");
}

#[test]
fn one_adamw_step_equals_burns_with_decay_and_clipping() {
    let net = config(false)
        .init_seeded(&Device::flex(), 5)
        .expect("valid");
    let c = case(&net, 6, 4);
    let (lr, wd, clip) = (3e-3, 0.05, 0.01);
    // burn: autodiff gradients, burn's AdamW with per-parameter norm clipping.
    let device = Device::flex().autodiff();
    let mut bnet = net.clone().train().fork(&device);
    let mut optim = AdamWConfig::new()
        .with_weight_decay(wd as f32)
        .with_grad_clipping(Some(burn::grad_clipping::GradientClippingConfig::Norm(
            clip as f32,
        )))
        .init();
    let mut fast = FastTcn::new(&net, AdamW::new(wd as f32, Some(clip as f32)));
    for step in 0..3 {
        let x = Tensor::<3>::from_data(TensorData::new(c.x.clone(), [c.size, 2, c.time]), &device);
        let mut rng = ModelRng::seed_from_u64(10 + step);
        let logits = bnet.forward_tail(x, c.skip, Some(&mut rng));
        let dims = logits.dims();
        let z = logits.clone().into_data().try_to_vec::<f32>().expect("f32");
        let loss = window_cross_entropy(&z, &c.targets, 3, true);
        let g = Tensor::<4>::from_data(TensorData::new(loss.grad.expect("grad"), dims), &device);
        let grads = GradientsParams::from_grads((logits * g).sum().backward(), &bnet);
        bnet = optim.step(lr, bnet, grads);

        let mut rng = ModelRng::seed_from_u64(10 + step);
        fast.loss_and_grads(&c.x, &c.targets, c.size, c.time, c.skip, Some(&mut rng));
        fast.adam_step(lr);
    }
    let want = bnet.valid();
    let got = fast.to_tcn();
    let pairs = [
        (
            got.blocks[0].conv1.conv.weight.val().flatten::<1>(0, 2),
            want.blocks[0].conv1.conv.weight.val().flatten::<1>(0, 2),
        ),
        (
            got.blocks[1]
                .downsample
                .as_ref()
                .expect("down")
                .weight
                .val()
                .flatten::<1>(0, 2),
            want.blocks[1]
                .downsample
                .as_ref()
                .expect("down")
                .weight
                .val()
                .flatten::<1>(0, 2),
        ),
        (
            got.blocks[2].conv2.conv.weight.val().flatten::<1>(0, 2),
            want.blocks[2].conv2.conv.weight.val().flatten::<1>(0, 2),
        ),
        (
            got.head.weight.val().flatten::<1>(0, 1),
            want.head.weight.val().flatten::<1>(0, 1),
        ),
        (
            got.head.bias.as_ref().expect("bias").val(),
            want.head.bias.as_ref().expect("bias").val(),
        ),
    ];
    let start = net
        .head
        .weight
        .val()
        .into_data()
        .try_to_vec::<f32>()
        .expect("f32");
    for (i, (a, b)) in pairs.into_iter().enumerate() {
        let a = a.into_data().try_to_vec::<f32>().expect("f32");
        let b = b.into_data().try_to_vec::<f32>().expect("f32");
        let d = max_diff(&a, &b);
        // Three steps of lr 3e-3 move a weight by up to ~1e-2; the paths agree far closer.
        assert!(d < 2e-5, "tensor {i}: weights differ by {d} after 3 steps");
    }
    let moved = got
        .head
        .weight
        .val()
        .into_data()
        .try_to_vec::<f32>()
        .expect("f32");
    assert!(
        moved.iter().zip(&start).any(|(a, b)| (a - b).abs() > 1e-4),
        "the step moved the head"
    );
}

/// A whole training through `Training`: the fused kernel twice with one seed gives identical
/// weights, and the burn kernel with that seed the same training up to rounding.
#[test]
fn fused_training_is_reproducible_and_follows_the_burn_kernel() {
    use crate::testutil::{features, toy_sequence};
    use crate::train::{TrainConfig, TrainKernel, Training};
    use crate::{Architecture, AugmentConfig};
    let seqs: Vec<_> = (0..4)
        .map(|i| toy_sequence(&format!("t{i}"), &format!("u{}", i % 2), 400, i))
        .collect();
    let val = [toy_sequence("v", "u9", 300, 99)];
    let arch = Architecture::Tcn(config(true).with_dropout(0.1));
    let cfg = TrainConfig::new()
        .with_crop_len(64)
        .with_batch_size(4)
        .with_lr(1e-2)
        .with_max_epochs(3)
        .with_patience(100)
        .with_grad_clip_norm(Some(1.0))
        .with_augment(
            AugmentConfig::new()
                .with_gain(0.1)
                .with_angle_offset_deg(3.0),
        )
        .with_seed(7);
    let run = |kernel: TrainKernel| {
        let cfg = cfg.clone().with_kernel(Some(kernel));
        let out = Training::new(
            &arch,
            &features(),
            &seqs.iter().collect::<Vec<_>>(),
            &[&val[0]],
            &cfg,
        )
        .run()
        .expect("trains");
        let losses: Vec<f64> = out.log.epochs.iter().map(|e| e.train_loss).collect();
        let probs = out.model.predict_sequence(&val[0]).expect("predicts");
        (
            losses,
            probs,
            out.model.meta.training.expect("summary").config.kernel,
        )
    };
    let a = run(TrainKernel::Fused);
    let b = run(TrainKernel::Fused);
    assert_eq!(a.0, b.0, "same seed, same losses");
    assert_eq!(
        a.1, b.1,
        "same seed, same weights (predictions bit for bit)"
    );
    assert_eq!(
        a.2,
        Some(TrainKernel::Fused),
        "the model card names the kernel"
    );
    let r = run(TrainKernel::Burn);
    assert_eq!(r.2, Some(TrainKernel::Burn));
    for (x, y) in a.0.iter().zip(&r.0) {
        assert!(
            (x - y).abs() < 1e-3 * y.abs(),
            "epoch losses {:?} vs burn {:?}",
            a.0,
            r.0
        );
    }
    let d = max_diff(&a.1, &r.1);
    assert!(
        d < 1e-2,
        "probabilities differ from the burn kernel's by {d}"
    );
}

/// A configuration written before `kernel` existed reads back as the burn path.
#[test]
fn an_old_training_config_reads_as_the_burn_kernel() {
    use crate::train::{TrainConfig, TrainKernel};
    let mut json = serde_json::to_value(TrainConfig::new()).expect("serialises");
    assert_eq!(json["kernel"], "fused");
    json.as_object_mut().expect("object").remove("kernel");
    let old: TrainConfig = serde_json::from_value(json).expect("old configs still load");
    assert_eq!(old.kernel, None);
    assert_eq!(old.effective_kernel(), TrainKernel::Burn);
    assert_eq!(TrainConfig::new().effective_kernel(), TrainKernel::Fused);
}
