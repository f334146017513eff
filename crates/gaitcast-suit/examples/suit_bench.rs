//! Per-sample latency of the suit pipeline: the time of one [`Pipeline::push`] (streaming TCN,
//! gait phase of both legs, step estimation at T2, references), of the TCN streamer alone and of
//! the controller alone (on windows computed beforehand).
//!
//! ```text
//! cargo run --example suit_bench -- [--model DIR] [--data data/hugadb-v1] [--sequence ID]
//!     [--samples N]
//! ```
//!
//! With `--model`, a trained TCN folder (e.g. `registry/runs/<id>/model`) runs over a HuGaDB
//! sequence of `--data` (the first, or `--sequence`). Without it, a freshly initialised TCN of the
//! paper's size (channels 16/32/64, kernel 5, dilations 1/2/4, N = 60; latency does not depend on
//! the weights' values) runs over a synthetic sequence. The sequence is repeated until `--samples`
//! pushes (default 20 000) have been timed, after 500 untimed warm-up pushes.

use std::path::PathBuf;
use std::time::Instant;

use gaitcast_data::{Dataset, Sequence};
use gaitcast_models::init::ModelRng;
use gaitcast_models::{
    Architecture, ComputeDevice, ModelMeta, Normalization, TcnConfig, TcnStreamer, TrainedModel,
};
use gaitcast_suit::{Controller, Pipeline, PipelineConfig, Sample, samples_from_sequence};
use rand::SeedableRng;

type Error = Box<dyn std::error::Error>;

fn main() -> Result<(), Error> {
    let mut model_dir: Option<PathBuf> = None;
    let mut data = PathBuf::from("data/hugadb-v1");
    let mut sequence: Option<String> = None;
    let mut n_samples = 20_000usize;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = || args.next().ok_or_else(|| format!("{a} needs a value"));
        match a.as_str() {
            "--model" => model_dir = Some(value()?.into()),
            "--data" => data = value()?.into(),
            "--sequence" => sequence = Some(value()?),
            "--samples" => n_samples = value()?.parse()?,
            other => return Err(format!("unknown argument {other}").into()),
        }
    }
    let (model, seq) = match &model_dir {
        Some(dir) => {
            let model = TrainedModel::load(dir)?;
            let ds = Dataset::open(&data)?;
            let entry = match &sequence {
                Some(id) => ds
                    .manifest
                    .sequences
                    .iter()
                    .find(|e| &e.id == id)
                    .ok_or_else(|| format!("no sequence {id} in {}", data.display()))?,
                None => ds
                    .manifest
                    .sequences
                    .first()
                    .ok_or_else(|| format!("no sequences in {}", data.display()))?,
            };
            let seq = ds.load(entry)?;
            println!(
                "model {} on {} ({} samples)",
                dir.display(),
                seq.id,
                seq.len()
            );
            (model, seq)
        }
        None => {
            let seqs = gaitcast_data::synth::generate(&gaitcast_data::synth::SynthConfig {
                users: 1,
                ..Default::default()
            })?;
            let seq = seqs
                .into_iter()
                .next()
                .ok_or("the generator made nothing")?;
            let model = fresh_tcn(&seq)?;
            println!(
                "freshly initialised paper-size TCN ({} parameters) on synthetic {} ({} samples)",
                model.parameter_count(),
                seq.id,
                seq.len()
            );
            (model, seq)
        }
    };
    let samples = samples_from_sequence(&seq, &model.meta.features)?;
    if samples.is_empty() {
        return Err("the sequence is empty".into());
    }
    let warmup = 500usize;

    // The whole pipeline.
    let mut pipeline = Pipeline::new(&model, PipelineConfig::default())?;
    let mut times = Vec::with_capacity(n_samples);
    let mut steps = 0usize;
    for (i, sample) in samples.iter().cycle().take(warmup + n_samples).enumerate() {
        let t0 = Instant::now();
        let out = pipeline.push(sample)?;
        let dt = t0.elapsed();
        steps += out.steps.len();
        if i >= warmup {
            times.push(dt.as_secs_f64() * 1e6);
        }
    }
    report("Pipeline::push", &mut times);
    println!("  ({steps} steps classified)");

    // The streamer alone, for comparison.
    let mut stream = TcnStreamer::new(&model)?;
    let mut times = Vec::with_capacity(n_samples);
    for (i, sample) in samples.iter().cycle().take(warmup + n_samples).enumerate() {
        let s: &Sample = sample;
        let t0 = Instant::now();
        let _ = stream.push(&s.features)?;
        let dt = t0.elapsed();
        if i >= warmup {
            times.push(dt.as_secs_f64() * 1e6);
        }
    }
    report("TcnStreamer::push", &mut times);

    // The controller alone (gait phase, step estimation, references), on windows computed
    // beforehand by the streamer.
    let mut stream = TcnStreamer::new(&model)?;
    let mut windows = Vec::with_capacity(samples.len());
    for s in &samples {
        windows.push(stream.push(&s.features)?.to_vec());
    }
    let mut controller = Controller::new(
        &PipelineConfig::default(),
        model.meta.rate_hz,
        model.meta.architecture.target_half(),
    )?;
    let mut times = Vec::with_capacity(n_samples);
    for (i, (sample, window)) in samples
        .iter()
        .zip(&windows)
        .cycle()
        .take(warmup + n_samples)
        .enumerate()
    {
        let t0 = Instant::now();
        let _ = controller.push(sample, window)?;
        let dt = t0.elapsed();
        if i >= warmup {
            times.push(dt.as_secs_f64() * 1e6);
        }
    }
    report("Controller::push", &mut times);
    let budget = 1e6 / model.meta.rate_hz;
    println!(
        "  (one sample at {} Hz: {budget:.0} µs)",
        model.meta.rate_hz
    );
    Ok(())
}

fn report(what: &str, times: &mut [f64]) {
    times.sort_by(f64::total_cmp);
    let n = times.len();
    let q = |p: f64| times[((p * (n - 1) as f64).round() as usize).min(n - 1)];
    let mean = times.iter().sum::<f64>() / n as f64;
    println!(
        "{what:<18} n {n}  mean {mean:.1} µs  p50 {:.1} µs  p99 {:.1} µs  max {:.1} µs",
        q(0.5),
        q(0.99),
        times[n - 1]
    );
}

/// The paper's TCN, freshly initialised, normalised on `seq`.
fn fresh_tcn(seq: &Sequence) -> Result<TrainedModel, Error> {
    let features = vec![
        "left_thigh_angle".to_string(),
        "right_thigh_angle".to_string(),
    ];
    let arch = Architecture::Tcn(TcnConfig::new(2));
    let device = ComputeDevice::Flex.device();
    let network = arch.init(&device, &mut ModelRng::seed_from_u64(0))?;
    let meta = ModelMeta {
        architecture: arch,
        normalization: Normalization::fit(&[seq], &features)?,
        features,
        classes: gaitcast_data::Class::ALL.to_vec(),
        rate_hz: seq.rate_hz,
        training: None,
    };
    Ok(TrainedModel::new(meta, network, device)?)
}
