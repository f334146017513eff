//! The fused banded step against burn's autodiff: loss, every parameter's gradient and the
//! forward's logits; the refusals.

use burn::module::{Module, ModuleVisitor, Param};
use burn::tensor::Gradients;
use rand::{Rng, SeedableRng};

use super::*;
use crate::loss::window_cross_entropy;
use crate::transformer::testing::{small, values as read};
use crate::transformer::{TransformerDesign, TransformerNet};

/// Every float parameter's gradient, in the module's visiting order.
struct Collect<'a> {
    grads: &'a Gradients,
    out: Vec<Vec<f32>>,
}

impl ModuleVisitor for Collect<'_> {
    fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
        self.out
            .push(p.val().grad(self.grads).map(read).unwrap_or_default());
    }
}

fn gradients(net: &BandedTransformer, grads: &Gradients) -> Vec<Vec<f32>> {
    let mut c = Collect {
        grads,
        out: Vec::new(),
    };
    net.visit(&mut c);
    c.out
}

fn banded(dropout: f64, decoder_layers: usize) -> BandedTransformer {
    let cfg = small(Some(TransformerDesign::Banded), 2)
        .with_decoder_layers(decoder_layers)
        .with_dropout(dropout);
    match cfg
        .init_seeded(&Device::flex().autodiff(), 1)
        .expect("valid")
    {
        TransformerNet::Banded(n) => n,
        TransformerNet::PerWindow(_) => panic!("asked for the banded design"),
    }
}

/// Inputs `[batch, 2, time]` and targets `[batch][time − skip][7]` (about a sixth missing).
fn case(batch: usize, time: usize, skip: usize, seed: u64) -> (Tensor<3>, Vec<i8>) {
    let mut rng = ModelRng::seed_from_u64(seed);
    let x: Vec<f32> = (0..batch * 2 * time)
        .map(|_| rng.random_range(-1.5f32..1.5))
        .collect();
    let targets = (0..batch * (time - skip) * 7)
        .map(|_| rng.random_range(-1i8..5).min(2))
        .collect();
    let x = Tensor::<3>::from_data(
        TensorData::new(x, [batch, 2, time]),
        &Device::flex().autodiff(),
    );
    (x, targets)
}

fn rel_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(1e-3f32, |m, v| m.max(v.abs()));
    crate::testutil::max_diff(a, b) / scale
}

/// The fused decoder, head and loss give burn's loss and every parameter's gradient (the
/// encoder's through the memory), with the same dropout masks from the same seed, for
/// stretches with and without zeros in front, and draw exactly as many random numbers.
#[test]
fn the_fused_step_equals_burns_loss_and_gradients() {
    for (dropout, time, skip) in [(0.0, 30, 8), (0.3, 30, 8), (0.3, 25, 3), (0.2, 20, 0)] {
        let what = format!("dropout {dropout}, time {time}, skip {skip}");
        let net = banded(dropout, 1);
        assert!(net.fused_fits());
        let (x, targets) = case(3, time, skip, 11);

        let mut rng = ModelRng::seed_from_u64(5);
        let logits = net.forward_tail(x.clone(), skip, Some(&mut rng));
        let dims = logits.dims();
        let want = window_cross_entropy(&read(logits.clone()), &targets, 3, true);
        let g = Tensor::<4>::from_data(
            TensorData::new(want.grad.clone().expect("grad"), dims),
            &logits.device(),
        );
        let want_grads = gradients(&net, &(logits * g).sum().backward());
        let want_next: u64 = rng.random();

        let mut rng = ModelRng::seed_from_u64(5);
        let got = net
            .fused_loss(x, skip, &targets, Some(&mut rng))
            .expect("fused");
        assert!(
            (got.mean - want.mean()).abs() < 1e-5,
            "{what}: loss {} vs {}",
            got.mean,
            want.mean()
        );
        assert_eq!(
            rng.random::<u64>(),
            want_next,
            "{what}: random draws differ"
        );
        let sur = got.surrogate.expect("targets");
        let got_grads = gradients(&net, &sur.backward());
        assert_eq!(got_grads.len(), want_grads.len());
        for (i, (g, w)) in got_grads.iter().zip(&want_grads).enumerate() {
            assert!(
                w.iter().any(|&v| v != 0.0),
                "{what}: burn's gradient of parameter {i} is all zero"
            );
            let d = rel_diff(g, w);
            assert!(d < 1e-4, "{what}: parameter {i} off by {d} (relative)");
        }
    }
}

/// The fused forward gives burn's logits without dropout (the network's dropout set, and
/// ignored), for stretches with and without zeros in front, and refuses a deeper decoder.
#[test]
fn the_fused_forward_equals_burns_logits() {
    for (dropout, batch, time, skip) in [(0.0, 3, 30, 8), (0.3, 2, 25, 3), (0.2, 5, 20, 0)] {
        let what = format!("dropout {dropout}, batch {batch}, time {time}, skip {skip}");
        let net = banded(dropout, 1);
        let (x, _) = case(batch, time, skip, 17);
        let want = read(net.forward_tail(x.clone(), skip, None));
        let got = net.fused_logits(x, skip).expect("fused");
        assert_eq!(got.len(), batch * (time - skip) * 7 * 3, "{what}");
        let d = rel_diff(&got, &want);
        assert!(d < 1e-5, "{what}: logits off by {d} (relative)");
    }
    let (x, _) = case(1, 20, 8, 3);
    let err = banded(0.1, 2).fused_logits(x, 8).expect_err("two layers");
    assert!(err.to_string().contains("one decoder layer"), "{err}");
}

/// Two decoder layers do not fit the fused step, and it says so instead of computing
/// something else.
#[test]
fn a_deeper_decoder_is_refused() {
    let net = banded(0.1, 2);
    assert!(!net.fused_fits());
    let (x, targets) = case(1, 20, 8, 3);
    let err = net
        .fused_loss(x, 8, &targets, None)
        .err()
        .expect("two decoder layers");
    assert!(err.to_string().contains("one decoder layer"), "{err}");
}

/// Targets that do not match the batch are an error naming the shapes.
#[test]
fn mismatched_targets_are_an_error() {
    let net = banded(0.1, 1);
    let (x, targets) = case(2, 20, 8, 3);
    let err = net
        .fused_loss(x, 8, &targets[1..], None)
        .err()
        .expect("short targets");
    assert!(
        err.to_string().contains("targets for a batch of 2"),
        "{err}"
    );
}
