//! `gaitcast suit`: the suit runtime (a suit node on zenoh running the streaming pipeline) and
//! `gaitcast suit eval` (the same pipeline replayed offline, results into the registry).

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use gaitcast_bridge::bundle;
use gaitcast_bridge::suit::SuitOptions;
use gaitcast_registry::ModelRef;
use gaitcast_suit::PipelineConfig;

use super::bridge::NetArgs;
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
    /// The lab's root document the suit is enrolled with (registry/trust/roots/<n>.json):
    /// bundles then need the root's publish role, and --trust is not read.
    #[arg(long, value_name = "ROOT_JSON")]
    pub root: Option<PathBuf>,
    /// With --root: how long the suit may go without a valid timestamp statement before it
    /// reports itself stale (none, or e.g. 90s, 30m, 24h).
    #[arg(long, default_value = "24h")]
    pub freshness_window: String,
    /// The suit's own secret key (gaitcast keys generate --suit <device>), which signs every
    /// ack; without it acks go unsigned and the lab never records them as accepted.
    #[arg(long)]
    pub key: Option<PathBuf>,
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
    /// With --imu: the rate the IMU publishes at, when it is not the model's (e.g. 58.8); each
    /// channel is then filtered and resampled causally to the model's rate, and a thigh that
    /// sends its raw sensor (`<side>_thigh_acc_x`, `_acc_z`, `_gyro_y`) is fused into its angle
    /// and rate by the causal import's own chain, sample for sample.
    #[arg(long, requires = "imu")]
    pub imu_rate_hz: Option<f64>,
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
    Ok(gaitcast_bridge::suit::load_pipeline_config(
        path.map(PathBuf::as_path),
    )?)
}

pub fn run(a: &SuitArgs) -> Result<bool> {
    match &a.command {
        Some(SuitCommand::Eval(e)) => eval(e).map(|_| true),
        None => run_suit(&a.run),
    }
}

/// The suit program, as `gaitcast-suit` runs it (one function in the bridge for both).
fn run_suit(a: &RunArgs) -> Result<bool> {
    let Some(device) = a.device.clone() else {
        bail!("give --device <name> (or `gaitcast suit eval …`)");
    };
    let options = SuitOptions {
        trust: a.trust.clone(),
        root: a.root.clone(),
        freshness_window: gaitcast_bridge::suit::parse_window(&a.freshness_window)?,
        key: a.key.clone(),
        state: a.state.clone(),
        replay: a.replay.clone(),
        sequences: a.sequences.clone(),
        user: a.user.clone(),
        imu: a.imu,
        imu_rate_hz: a.imu_rate_hz,
        pace: gaitcast_bridge::suit::parse_pace(&a.pace)?,
        wait_model_s: a.wait_model,
        for_s: a.for_s,
        max_bundle_bytes: a.max_bundle_bytes,
        pipeline: a.pipeline.clone(),
        net: a.net.suit(),
        tls: a.net.suit_tls(&device)?,
        insecure_plain_tcp: a.net.insecure_plain_tcp,
        device,
    };
    Ok(gaitcast_bridge::suit::run(
        &options,
        &mut |line| println!("{line}"),
        &mut |warning| eprintln!("{warning}"),
    )?)
}

pub(crate) fn eval(a: &EvalArgs) -> Result<()> {
    let reference: ModelRef = a.model.parse()?;
    let models = open_read()?.models_matching(&reference)?;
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
