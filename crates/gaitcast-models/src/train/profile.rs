//! Where a training step's time goes (ignored; run by hand).

use super::*;
use crate::batch::Crop;
use crate::tcn::TcnConfig;
use crate::testutil::{features, toy_sequence};

/// Where a training step's time goes (batch 32 × 512, default TCN). Run with
/// `cargo test -p gaitcast-models step_profile -- --ignored --nocapture`.
#[test]
#[ignore]
fn step_profile() {
    let seqs: Vec<Sequence> = (0..8).map(|i| toy_sequence("s", "u1", 3000, i)).collect();
    let refs: Vec<&Sequence> = seqs.iter().collect();
    let window = TargetWindow::new(60);
    let prepared = prepare(&refs, &features(), window).expect("prepares");
    let norm = Normalization::fit(&refs, &features()).expect("fits");
    let shape = CropShape {
        history: 56,
        len: 512,
    };
    let crops: Vec<Crop> = (0..32)
        .map(|i| Crop {
            seq: i % 8,
            start: 100 + 10 * i,
            skip: 56,
        })
        .collect();
    let device = Device::flex().autodiff();
    let mut rng = ModelRng::seed_from_u64(0);
    let mut net = TcnConfig::new(2).init(&device, &mut rng).expect("valid");
    let mut optim = AdamWConfig::new().init();
    let time = |label: &str, t: Instant| {
        println!("{label:>12}: {:7.1} ms", t.elapsed().as_secs_f64() * 1e3)
    };
    for rep in 0..3 {
        println!("rep {rep}");
        let t = Instant::now();
        let batch = make_batch(&prepared, &crops, shape, window, 3, &norm, None);
        let x = input_tensor(&batch, &device);
        time("batch", t);
        let t = Instant::now();
        let logits = net.forward_tail(x.clone(), 56, Some(&mut rng));
        let z = read_f32(logits.clone()).expect("f32");
        time("forward", t);
        let t = Instant::now();
        let dims = logits.dims();
        let loss = window_cross_entropy(&z, &batch.targets, 3, true);
        let g = Tensor::<4>::from_data(TensorData::new(loss.grad.expect("grad"), dims), &device);
        let surrogate = (logits * g).sum();
        time("loss", t);
        let t = Instant::now();
        let grads = surrogate.backward();
        time("backward", t);
        let t = Instant::now();
        let grads = GradientsParams::from_grads(grads, &net);
        net = optim.step(1e-3, net, grads);
        let _ = net.head.weight.val().into_data();
        time("optim", t);
        let plain = net.valid();
        let xp = x.clone().inner();
        let t = Instant::now();
        let _ = plain.forward_tail(xp, 56, None).into_data();
        time("fwd no-grad", t);
    }
}
