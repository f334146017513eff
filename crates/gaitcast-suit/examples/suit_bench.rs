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

use gaitcast_data::{Dataset, Sequence};
use gaitcast_models::init::ModelRng;
use gaitcast_models::stream::timing::{Latency, time_each};
use gaitcast_models::{
    Architecture, ComputeDevice, ModelMeta, Normalization, TcnConfig, TcnStreamer, TrainedModel,
};
use gaitcast_suit::{Controller, Pipeline, PipelineConfig, samples_from_sequence};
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
    let at = |k: usize| &samples[k % samples.len()];

    // The whole pipeline.
    let mut pipeline = Pipeline::new(&model, PipelineConfig::default())?;
    let mut steps = 0usize;
    let mut failed = None;
    let latency = time_each(warmup, n_samples, |k| match pipeline.push(at(k)) {
        Ok(out) => steps += out.steps.len(),
        Err(e) => failed = Some(e),
    });
    if let Some(e) = failed {
        return Err(e.into());
    }
    report("Pipeline::push", &latency);
    println!("  ({steps} steps classified)");

    // The streamer alone, for comparison.
    let mut stream = TcnStreamer::new(&model)?;
    println!("  (TCN kernel: {})", stream.kernel().name());
    let mut failed = None;
    let latency = time_each(warmup, n_samples, |k| {
        if let Err(e) = stream.push(&at(k).features) {
            failed = Some(e);
        }
    });
    if let Some(e) = failed {
        return Err(e.into());
    }
    report("TcnStreamer::push", &latency);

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
    let mut failed = None;
    let latency = time_each(warmup, n_samples, |k| {
        let i = k % samples.len();
        if let Err(e) = controller.push(&samples[i], &windows[i]) {
            failed = Some(e);
        }
    });
    if let Some(e) = failed {
        return Err(e.into());
    }
    report("Controller::push", &latency);
    let budget = 1e6 / model.meta.rate_hz;
    println!(
        "  (one sample at {} Hz: {budget:.0} µs)",
        model.meta.rate_hz
    );
    Ok(())
}

fn report(what: &str, latency: &Latency) {
    println!("{what:<18} {}", latency.describe());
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
