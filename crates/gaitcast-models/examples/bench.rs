//! Speed of the models crate on this machine: streaming inference per sample (against the
//! batch pass, in the same process), and training time per epoch on the synthetic protocol.
//!
//! ```text
//! cargo run -p gaitcast-models --example bench [-- --users 5 --epochs 2 --stream 20000]
//! ```
//!
//! Prints numbers only; nothing here is asserted (see the crate's tests for behaviour).

use std::time::Instant;

use burn::prelude::*;
use gaitcast_data::Class;
use gaitcast_data::synth::{SynthConfig, generate};
use gaitcast_models::init::ModelRng;
use gaitcast_models::{
    Architecture, ModelMeta, Normalization, TcnConfig, TcnStreamer, TrainConfig, TrainedModel,
    TransformerConfig, train_with_progress,
};
use rand::SeedableRng;

fn arg(name: &str, default: usize) -> usize {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let users = arg("--users", 5);
    let epochs = arg("--epochs", 2);
    let stream_len = arg("--stream", 20_000);
    let tf_steps = arg("--tf-steps", 20);
    let features = vec![
        "left_thigh_angle".to_string(),
        "right_thigh_angle".to_string(),
    ];

    // Streaming against the batch pass, default TCN (random weights; speed does not care).
    let arch = Architecture::Tcn(TcnConfig::new(2));
    let device = Device::flex();
    let network = arch.init(&device, &mut ModelRng::seed_from_u64(0))?;
    let meta = ModelMeta {
        architecture: arch,
        features: features.clone(),
        classes: Class::ALL.to_vec(),
        rate_hz: 30.0,
        normalization: Normalization::identity(2),
        training: None,
    };
    let model = TrainedModel::new(meta, network, device)?;
    let x: Vec<[f32; 2]> = (0..stream_len)
        .map(|t| {
            let p = t as f32 * 0.2;
            [20.0 * p.sin(), 20.0 * (p + 3.1).sin()]
        })
        .collect();
    let mut stream = TcnStreamer::new(&model)?;
    for s in x.iter().take(1000) {
        stream.push(s)?; // warm-up
    }
    stream.reset();
    let t0 = Instant::now();
    let mut checksum = 0f32;
    for s in &x {
        checksum += stream.push(s)?[0];
    }
    let stream_us = t0.elapsed().as_secs_f64() * 1e6 / stream_len as f64;
    let cols: Vec<Vec<f32>> = (0..2).map(|f| x.iter().map(|s| s[f]).collect()).collect();
    let col_refs: Vec<&[f32]> = cols.iter().map(Vec::as_slice).collect();
    let t0 = Instant::now();
    let batch = model.predict_columns(&col_refs)?;
    let batch_us = t0.elapsed().as_secs_f64() * 1e6 / stream_len as f64;
    println!(
        "TCN {} params: streaming {stream_us:.2} µs/sample (one core), batch pass {batch_us:.2} \
         µs/sample; ratio {:.2} (checksum {checksum:.3}, {} outputs)",
        model.parameter_count(),
        stream_us / batch_us,
        batch.len()
    );

    // Training time per epoch on the synthetic protocol.
    let seqs = generate(&SynthConfig {
        users,
        seed: 0,
        rate_hz: 30.0,
    })?;
    let samples: usize = seqs.iter().map(|s| s.len()).sum();
    let (val, fit): (Vec<_>, Vec<_>) = seqs.iter().partition(|s| s.user.as_str() == "u01");
    let fit_samples: usize = fit.iter().map(|s| s.len()).sum();
    println!(
        "synthetic: {} users, {} sequences, {samples} samples; training on {} sequences \
         ({fit_samples} samples), validating on {}",
        users,
        seqs.len(),
        fit.len(),
        val.len()
    );
    let cfg = TrainConfig::new()
        .with_max_epochs(epochs)
        .with_patience(epochs);
    let arch = Architecture::Tcn(TcnConfig::new(2));
    let t0 = Instant::now();
    let out = train_with_progress(&arch, &features, &fit, &val, &cfg, &mut |e| {
        println!(
            "  tcn epoch {}: {} steps, train loss {:.4}, val loss {:.4}, val AUROC@0 {:.3}, \
             {:.1} s ({:.0} ms/step incl. validation)",
            e.epoch,
            e.steps,
            e.train_loss,
            e.val_loss.unwrap_or(f64::NAN),
            e.val_auroc0.unwrap_or(f64::NAN),
            e.seconds,
            e.seconds * 1e3 / e.steps as f64
        )
    })?;
    println!("  tcn total {:.1} s", t0.elapsed().as_secs_f64());
    let _ = out;

    let arch = Architecture::Transformer(TransformerConfig::new(2));
    let cfg = TrainConfig::transformer()
        .with_max_epochs(1)
        .with_max_steps_per_epoch(Some(tf_steps))
        .with_val_auroc(false);
    let out = train_with_progress(&arch, &features, &fit, &[], &cfg, &mut |e| {
        println!(
            "  transformer ({} crops × {} steps per batch): {} steps in {:.1} s ({:.0} ms/step)",
            cfg.batch_size,
            cfg.crop_len,
            e.steps,
            e.seconds,
            e.seconds * 1e3 / e.steps as f64
        )
    })?;
    println!("  transformer {} params", out.model.parameter_count());
    Ok(())
}
