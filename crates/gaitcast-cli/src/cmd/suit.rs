//! `gaitcast suit`: the suit runtime (a suit node on zenoh running the streaming pipeline) and
//! `gaitcast suit eval` (the same pipeline replayed offline, results into the registry).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use gaitcast_bridge::TrustStore;
use gaitcast_bridge::bundle::{self, Contract, Policy};
use gaitcast_bridge::node::{NodeConfig, Pace, SuitNode};
use gaitcast_data::Dataset;
use gaitcast_registry::ModelEntry;
use gaitcast_suit::{PipelineConfig, samples_from_sequence};

use super::bridge::{NetArgs, by_id_prefix, model_ids, quote};
use super::registry::open_read;

#[derive(Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct SuitArgs {
    #[command(subcommand)]
    pub command: Option<SuitCommand>,
    #[command(flatten)]
    pub run: RunArgs,
}

#[derive(Subcommand)]
pub enum SuitCommand {
    /// Replay recorded sequences through the suit pipeline offline and record step accuracy
    /// and mode-switch latency in the registry (views suit_steps, suit_switches).
    Eval(EvalArgs),
}

#[derive(Args)]
pub struct RunArgs {
    /// The suit's device name (its zenoh keys are gaitcast/suits/<device>/…).
    #[arg(long)]
    pub device: Option<String>,
    /// Public keys (or folders of .pub files) whose bundles the suit accepts.
    #[arg(long = "trust", default_value = "keys/lab.pub")]
    pub trust: Vec<PathBuf>,
    /// Where the suit keeps its accepted models (default .gaitcast-suit/<device>).
    #[arg(long)]
    pub state: Option<PathBuf>,
    /// Replay a canonical dataset folder (e.g. data/hugadb-v1) as the IMU input.
    #[arg(long)]
    pub replay: Option<PathBuf>,
    /// With --replay: only this sequence (repeatable; default: the first sequence).
    #[arg(long = "sequence")]
    pub sequences: Vec<String>,
    /// With --replay: every sequence of this user.
    #[arg(long)]
    pub user: Option<String>,
    /// Read IMU samples from gaitcast/suits/<device>/imu instead (JSON, see the bridge docs).
    #[arg(long, conflicts_with = "replay")]
    pub imu: bool,
    /// `max` (as fast as possible), `real` (the data rate) or a speed-up factor such as 4.
    #[arg(long, default_value = "real")]
    pub pace: String,
    /// Seconds to wait for a model before the input starts.
    #[arg(long, default_value_t = 30.0)]
    pub wait_model: f64,
    /// Without --replay or --imu: serve model updates for this many seconds (default: forever).
    #[arg(long = "for")]
    pub for_s: Option<f64>,
    /// The largest bundle the suit accepts, in bytes.
    #[arg(long, default_value_t = bundle::DEFAULT_MAX_BYTES)]
    pub max_bundle_bytes: usize,
    /// The pipeline settings (YAML with `phase:` and `reference:`; defaults when absent).
    #[arg(long)]
    pub pipeline: Option<PathBuf>,
    #[command(flatten)]
    pub net: NetArgs,
}

#[derive(Args)]
pub struct EvalArgs {
    /// `experiment:model` (every fold of it) or a model id (or unique prefix).
    pub model: String,
    /// The canonical dataset whose held-out users are replayed.
    #[arg(long, default_value = "data/hugadb-v1")]
    pub data: PathBuf,
    /// The pipeline settings (YAML with `phase:` and `reference:`).
    #[arg(long)]
    pub pipeline: Option<PathBuf>,
}

fn pipeline_config(path: Option<&PathBuf>) -> Result<PipelineConfig> {
    let Some(path) = path else {
        return Ok(PipelineConfig::default());
    };
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let config: PipelineConfig =
        serde_yaml::from_str(&text).with_context(|| format!("{}", path.display()))?;
    config
        .check()
        .with_context(|| format!("{}: invalid pipeline settings", path.display()))?;
    Ok(config)
}

fn pace(text: &str) -> Result<Pace> {
    Ok(match text {
        "max" => Pace::Max,
        "real" => Pace::RealTime(1.0),
        other => match other.parse::<f64>() {
            Ok(f) if f.is_finite() && f > 0.0 => Pace::RealTime(f),
            _ => bail!("--pace {other:?}: use max, real or a positive factor"),
        },
    })
}

pub fn run(a: &SuitArgs) -> Result<bool> {
    match &a.command {
        Some(SuitCommand::Eval(e)) => eval(e).map(|_| true),
        None => run_suit(&a.run),
    }
}

fn run_suit(a: &RunArgs) -> Result<bool> {
    let Some(device) = a.device.clone() else {
        bail!("give --device <name> (or `gaitcast suit eval …`)");
    };
    let trust = TrustStore::read(&a.trust)?;
    let state = a
        .state
        .clone()
        .unwrap_or_else(|| PathBuf::from(".gaitcast-suit").join(&device));
    let net = a.net.suit();
    let node = SuitNode::start(NodeConfig {
        device: device.clone(),
        net: net.clone(),
        policy: Policy {
            trust: trust.clone(),
            contract: Contract::default(),
            max_bytes: a.max_bundle_bytes,
        },
        state_dir: state.clone(),
        pipeline: pipeline_config(a.pipeline.as_ref())?,
    })?;
    println!(
        "suit {device}: trusting {}, state {}, listen {:?}, connect {:?}, serving {}",
        trust.ids().join(", "),
        state.display(),
        net.listen,
        net.connect,
        node.serving().as_deref().unwrap_or("nothing yet")
    );
    let pace = pace(&a.pace)?;
    if a.replay.is_none() && !a.imu {
        let deadline = a.for_s.map(|s| Instant::now() + Duration::from_secs_f64(s));
        let mut last = node.serving();
        while deadline.is_none_or(|d| Instant::now() < d) {
            std::thread::sleep(Duration::from_millis(100));
            let now = node.serving();
            if now != last {
                println!(
                    "suit {device}: now serving {}",
                    now.as_deref().unwrap_or("nothing")
                );
                last = now;
            }
        }
        return Ok(true);
    }
    let waited = Instant::now();
    while node.serving().is_none() && waited.elapsed().as_secs_f64() < a.wait_model {
        std::thread::sleep(Duration::from_millis(50));
    }
    let Some(model) = node.serving() else {
        bail!(
            "suit {device}: no model within {} s (publish one with `gaitcast publish`)",
            a.wait_model
        );
    };
    println!("suit {device}: serving {model}; input starts");
    let summary = if let Some(dir) = &a.replay {
        let data = Dataset::open(dir)?;
        let entries: Vec<_> = data
            .manifest
            .sequences
            .iter()
            .filter(|s| {
                if !a.sequences.is_empty() {
                    a.sequences.contains(&s.id)
                } else if let Some(user) = &a.user {
                    &s.user == user
                } else {
                    true
                }
            })
            .take(if a.sequences.is_empty() && a.user.is_none() {
                1
            } else {
                usize::MAX
            })
            .collect();
        if entries.is_empty() {
            bail!("{}: no sequence matches --sequence/--user", dir.display());
        }
        let mut samples = Vec::new();
        for e in &entries {
            let seq = data.load(e)?;
            samples.extend(samples_from_sequence(&seq, node.features())?);
        }
        println!(
            "suit {device}: replaying {} sequences, {} samples ({:.0} s of data)",
            entries.len(),
            samples.len(),
            samples.len() as f64 / 30.0
        );
        node.run(samples, pace, |_| {})?
    } else {
        node.run(
            node.imu_samples(Duration::from_secs(10))?,
            Pace::Max,
            |_| {},
        )?
    };
    println!(
        "suit {device}: {} samples ({} without a model), {} steps (SA {}, LG {}, SD {}), {} model swaps, {:.1} s",
        summary.samples,
        summary.without_model,
        summary.steps,
        summary.step_classes[0],
        summary.step_classes[1],
        summary.step_classes[2],
        summary.swaps,
        summary.wall_s
    );
    println!(
        "suit {device}: latency per sample inside the runtime: mean {:.1} µs, p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs",
        summary.latency_mean_us,
        summary.latency_p50_us,
        summary.latency_p99_us,
        summary.latency_max_us
    );
    Ok(true)
}

/// `experiment:model` → every model of it in the experiment; otherwise one model by id prefix.
fn models_of(reference: &str) -> Result<Vec<ModelEntry>> {
    let reg = open_read()?;
    let sql = match reference.split_once(':') {
        Some((experiment, model)) => format!(
            "SELECT m.model_id FROM models AS m JOIN experiment_runs AS e USING (run_id) \
             WHERE e.experiment = {} AND m.model = {} ORDER BY m.model_id",
            quote(experiment),
            quote(model)
        ),
        None => by_id_prefix(reference),
    };
    let ids = model_ids(&reg, &sql)?;
    if ids.is_empty() {
        bail!("no model matches {reference:?} in the registry");
    }
    if !reference.contains(':') && ids.len() > 1 {
        bail!(
            "{reference:?} matches {} models: {}",
            ids.len(),
            ids.join(", ")
        );
    }
    ids.iter()
        .map(|id| {
            reg.model(id)?
                .with_context(|| format!("model {id} vanished from the catalog"))
        })
        .collect()
}

pub(crate) fn eval(a: &EvalArgs) -> Result<()> {
    let models = models_of(&a.model)?;
    let config = pipeline_config(a.pipeline.as_ref())?;
    let ws = gaitcast_runner::Workspace::at(std::env::current_dir().context("the current folder")?);
    println!(
        "suit eval: {} models of {} on {}",
        models.len(),
        a.model,
        a.data.display()
    );
    let result = gaitcast_runner::suit_eval::evaluate(&ws, &models, &a.data, &config, |line| {
        println!("{line}")
    })?;
    println!("\nuser  steps  accuracy  switches  missed  median latency  mean latency");
    for m in &result.models {
        for u in &m.users {
            println!("{}", summary_row(&u.user, &u.summary));
        }
    }
    println!("{}", summary_row("all", &result.summary));
    let samples: usize = result.models.iter().map(|m| m.samples).sum();
    let seconds: f64 = result.models.iter().map(|m| m.seconds).sum();
    println!(
        "\n{samples} samples in {seconds:.1} s ({:.1} µs per sample, pipeline and scoring); \
         written to {} (views suit_steps, suit_switches)",
        seconds / samples.max(1) as f64 * 1e6,
        result.dir.display()
    );
    Ok(())
}

/// One line of the evaluation table.
fn summary_row(who: &str, s: &gaitcast_suit::EvalSummary) -> String {
    let latency = |x: Option<f64>| x.map_or("-".into(), |x| format!("{x:+.2} s"));
    format!(
        "{who:<5} {:>5}  {:>8}  {:>8}  {:>6}  {:>14}  {:>12}",
        s.n_steps,
        s.accuracy.map_or("-".into(), |x| format!("{x:.3}")),
        s.n_switches,
        s.n_missed,
        latency(s.latency_median_s),
        latency(s.latency_mean_s),
    )
}
