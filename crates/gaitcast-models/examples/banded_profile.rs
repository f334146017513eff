//! Where a training step of the banded Transformer goes: forward and
//! backward of the whole network at the TCN's shape (batch 32 × (56 + 512) samples), then of
//! its parts on their own at the shapes they see in that step (an encoder layer's attention and
//! feed-forward block, the decoder's first layer (learned queries broadcast over the steps) and
//! later layers (a query per step), the head with the loss).
//!
//! ```text
//! cargo run --example banded_profile -- [--reps 3 --queries 11 --decoder-layers 2 --batch 32]
//! ```
//!
//! Prints milliseconds (median of `--reps` after one warm-up) and the load average.

use std::time::Instant;

use burn::prelude::*;
use gaitcast_models::init::{ModelRng, uniform_tensor};
use gaitcast_models::loss::target_window_loss;
use gaitcast_models::net::SequenceNet;
use gaitcast_models::transformer::{TransformerConfig, TransformerDesign, TransformerNet};
use rand::SeedableRng;

mod common;
use common::{arg, load_average, median};

/// Median milliseconds of the forward (`f` builds a scalar loss) and of its backward.
fn time(reps: usize, mut f: impl FnMut() -> Tensor<1>) -> (f64, f64) {
    let (mut fw, mut bw) = (Vec::new(), Vec::new());
    for rep in 0..=reps {
        let t0 = Instant::now();
        let loss = f();
        // Forces the forward (burn-flex is eager, this only reads the scalar).
        let _ = loss.clone().into_scalar::<f32>();
        let t1 = Instant::now();
        let grads = loss.backward();
        drop(grads);
        let t2 = Instant::now();
        if rep > 0 {
            fw.push((t1 - t0).as_secs_f64() * 1e3);
            bw.push((t2 - t1).as_secs_f64() * 1e3);
        }
    }
    (median(fw), median(bw))
}

fn line(name: &str, (f, b): (f64, f64)) {
    println!(
        "  {name:<34} forward {f:8.1} ms  backward {b:8.1} ms  total {:8.1} ms",
        f + b
    );
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let reps = arg("--reps", 3);
    let batch = arg("--batch", 32);
    let crop = 512;
    println!("load average at the start: {}", load_average());
    let device = Device::flex().autodiff();
    let defaults = TransformerConfig::new(2);
    let cfg = defaults
        .clone()
        .with_design(Some(TransformerDesign::Banded))
        .with_decoder_queries(arg("--queries", defaults.decoder_queries))
        .with_decoder_layers(arg("--decoder-layers", defaults.decoder_layers));
    let mut rng = ModelRng::seed_from_u64(0);
    let net = cfg.init(&device, &mut rng)?;
    let m = cfg.input_window - 1;
    let (g, per_query) = cfg.query_layout();
    let w = 2 * cfg.target_half + 1;
    println!(
        "banded, batch {batch} × ({m} + {crop}), {} encoder + {} decoder layers, {g} queries of \
         {per_query} offsets, {} parameters",
        cfg.encoder_layers,
        cfg.decoder_layers,
        net.parameter_count()
    );
    let x = uniform_tensor([batch, 2, m + crop], 1.0, &mut rng, &device);
    let onehot = Tensor::<4>::ones([batch, crop, w, 3], &device) / 3.0;
    let count = batch * crop * w;

    let mut r = ModelRng::seed_from_u64(1);
    line(
        "whole step (dropout on)",
        time(reps, || {
            target_window_loss(
                net.forward_tail(x.clone(), m, Some(&mut r)),
                onehot.clone(),
                count,
            )
        }),
    );
    line(
        "whole step (no dropout)",
        time(reps, || {
            target_window_loss(net.forward_tail(x.clone(), m, None), onehot.clone(), count)
        }),
    );
    let TransformerNet::Banded(b) = &net else {
        unreachable!("asked for the banded design")
    };
    let d = cfg.d_model;
    let (bands, decoder_band) = cfg.bands();
    let enc_len = m + crop - bands[0];
    let y = uniform_tensor([batch, m + crop, d], 1.0, &mut rng, &device);
    let enc = &b.encoder[0];
    for (layout, shifted) in [("shifted", true), ("blocked", false)] {
        line(
            &format!("encoder attention (band {}, {layout})", bands[0]),
            time(reps, || {
                let q = y.clone().reshape([batch, m + crop, 1, d]);
                let a = &enc.attention;
                if shifted {
                    a.forward_shifted(q, y.clone()).sum()
                } else {
                    a.forward_blocked(q, y.clone()).sum()
                }
            }),
        );
    }
    line(
        "encoder feed-forward",
        time(reps, || enc.ff.forward(y.clone()).sum()),
    );
    let mem_len = crop + decoder_band;
    let memory = uniform_tensor([batch, mem_len, d], 1.0, &mut rng, &device);
    let dec = &b.decoder[0];
    let attend = |q: Tensor<4>, shifted: bool| {
        let a = &dec.attention;
        let q = dec.norm.forward(q);
        if shifted {
            a.forward_shifted(q, memory.clone())
        } else {
            a.forward_blocked(q, memory.clone())
        }
    };
    let qs = uniform_tensor([batch, mem_len, g, d], 1.0, &mut rng, &device);
    for (layout, shifted) in [("shifted", true), ("blocked", false)] {
        line(
            &format!("decoder layer 1 ({g} queries, band {decoder_band}, {layout})"),
            time(reps, || {
                let q = b.queries.val().reshape([1, 1, g, d]);
                (q.clone() + attend(q, shifted)).sum()
            }),
        );
        line(
            &format!("decoder later layer ({layout})"),
            time(reps, || (qs.clone() + attend(qs.clone(), shifted)).sum()),
        );
    }
    let qh = uniform_tensor([batch, crop, g, d], 1.0, &mut rng, &device);
    line(
        "head and loss",
        time(reps, || {
            let logits = b.head.forward(b.head_norm.forward(qh.clone())).reshape([
                batch,
                crop,
                g * per_query,
                3,
            ]);
            let logits = if g * per_query == w {
                logits
            } else {
                logits.narrow(2, 0, w)
            };
            target_window_loss(logits, onehot.clone(), count)
        }),
    );
    println!("(encoder tokens per layer: about {enc_len}; decoder memory: {mem_len})");
    println!("load average at the end: {}", load_average());
    Ok(())
}
