//! `gaitcast-suit`: the program that runs on a suit.
//!
//! It is `gaitcast suit` without the lab: the same flags, the same library function
//! ([`gaitcast_bridge::suit::run`]), and a dependency graph that holds neither DuckDB, the
//! registry nor the runner (a test of this crate checks it), so a suit's image carries only
//! what verifies, installs and runs a model.
//!
//! ```text
//! gaitcast-suit --device suit-01 --root root-1.json --key keys/suits/suit-01.key \
//!     --connect tls/10.0.0.2:7447 --tls-dir keys/tls --imu
//! ```
//!
//! Off loopback the link is TLS with mutual authentication (`--tls-dir` holds `ca.crt` and
//! `suits/<device>.crt` and `.key` from `gaitcast keys tls-cert --suit <device>`); a plain
//! `tcp/` endpoint off loopback is refused unless `--insecure-plain-tcp` is given.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use gaitcast_bridge::bundle::DEFAULT_MAX_BYTES;
use gaitcast_bridge::suit::{self, SuitOptions};
use gaitcast_bridge::{NetConfig, Result, TlsIdentity};

/// Run a suit: accept signed model bundles from the lab over zenoh, verify and install them,
/// run the streaming pipeline on replayed or zenoh IMU samples and publish the step classes.
#[derive(Parser)]
#[command(name = "gaitcast-suit", version)]
struct Args {
    /// The suit's device name (its zenoh keys are gaitcast/suits/<device>/…).
    #[arg(long)]
    device: String,
    /// Public keys (or folders of .pub files) whose bundles the suit accepts (without --root).
    #[arg(long = "trust", default_value = "keys/lab.pub")]
    trust: Vec<PathBuf>,
    /// The lab's root document the suit is enrolled with (registry/trust/roots/<n>.json, from
    /// `gaitcast keys root init`): bundles then need the root's publish role, and --trust is
    /// not read.
    #[arg(long, value_name = "ROOT_JSON")]
    root: Option<PathBuf>,
    /// With --root: how long the suit may go without a valid timestamp statement from the lab
    /// before it reports itself stale (none, or e.g. 90s, 30m, 24h).
    #[arg(long, default_value = "24h")]
    freshness_window: String,
    /// The suit's own secret key (gaitcast keys generate --suit <device>), which signs every
    /// ack; without it acks go unsigned and the lab never records them as accepted.
    #[arg(long)]
    key: Option<PathBuf>,
    /// Where the suit keeps its accepted models (default .gaitcast-suit/<device>).
    #[arg(long)]
    state: Option<PathBuf>,
    /// Replay a canonical dataset folder (e.g. data/hugadb-v1) as the IMU input.
    #[arg(long)]
    replay: Option<PathBuf>,
    /// With --replay: only this sequence (repeatable; default: the first sequence).
    #[arg(long = "sequence")]
    sequences: Vec<String>,
    /// With --replay: every sequence of this user.
    #[arg(long)]
    user: Option<String>,
    /// Read IMU samples from gaitcast/suits/<device>/imu instead (JSON, see the bridge docs).
    #[arg(long, conflicts_with = "replay")]
    imu: bool,
    /// With --imu: the rate the IMU publishes at, when it is not the model's (e.g. 60); each
    /// channel is then filtered and resampled causally to the model's rate, as the causal import
    /// does.
    #[arg(long, requires = "imu")]
    imu_rate_hz: Option<f64>,
    /// `max` (as fast as possible), `real` (the data rate) or a speed-up factor such as 4.
    #[arg(long, default_value = "real")]
    pace: String,
    /// Seconds to wait for a model before the input starts.
    #[arg(long, default_value_t = 30.0)]
    wait_model: f64,
    /// Without --replay or --imu: serve model updates for this many seconds (default: forever).
    #[arg(long = "for")]
    for_s: Option<f64>,
    /// The largest bundle the suit accepts, in bytes.
    #[arg(long, default_value_t = DEFAULT_MAX_BYTES)]
    max_bundle_bytes: usize,
    /// The pipeline settings (YAML with `phase:` and `reference:`; defaults when absent).
    #[arg(long)]
    pipeline: Option<PathBuf>,
    /// A zenoh endpoint to listen on (repeatable), e.g. tcp/127.0.0.1:7447.
    #[arg(long = "listen", value_name = "ENDPOINT")]
    listen: Vec<String>,
    /// A zenoh endpoint to connect to (repeatable; default tcp/127.0.0.1:7447). Off
    /// loopback use tls/<host>:<port> with the suit's TLS identity.
    #[arg(long = "connect", value_name = "ENDPOINT")]
    connect: Vec<String>,
    /// The folder of the suit's TLS files (ca.crt, suits/<device>.crt and .key, from
    /// `gaitcast keys tls-cert --suit <device>`): mutual TLS and access control for tls/
    /// endpoints.
    #[arg(long, value_name = "DIR")]
    tls_dir: Option<PathBuf>,
    /// The lab's CA certificate (instead of <tls-dir>/ca.crt).
    #[arg(long, value_name = "PEM")]
    tls_ca: Option<PathBuf>,
    /// The suit's certificate (instead of <tls-dir>/suits/<device>.crt).
    #[arg(long, value_name = "PEM")]
    tls_cert: Option<PathBuf>,
    /// The suit's certificate key (instead of <tls-dir>/suits/<device>.key).
    #[arg(long, value_name = "PEM")]
    tls_key: Option<PathBuf>,
    /// Accept plain tcp endpoints off loopback: unencrypted and unauthenticated (warned about
    /// at every start).
    #[arg(long)]
    insecure_plain_tcp: bool,
}

impl Args {
    fn options(self) -> Result<SuitOptions> {
        let net = if self.listen.is_empty() && self.connect.is_empty() {
            NetConfig::suit()
        } else {
            NetConfig {
                listen: self.listen,
                connect: self.connect,
            }
        };
        let tls = TlsIdentity::suit_from_flags(
            self.tls_dir.as_deref(),
            self.tls_ca.as_deref(),
            self.tls_cert.as_deref(),
            self.tls_key.as_deref(),
            &self.device,
        )?;
        Ok(SuitOptions {
            pace: suit::parse_pace(&self.pace)?,
            tls,
            insecure_plain_tcp: self.insecure_plain_tcp,
            device: self.device,
            trust: self.trust,
            root: self.root,
            freshness_window: suit::parse_window(&self.freshness_window)?,
            key: self.key,
            state: self.state,
            replay: self.replay,
            sequences: self.sequences,
            user: self.user,
            imu: self.imu,
            imu_rate_hz: self.imu_rate_hz,
            wait_model_s: self.wait_model,
            for_s: self.for_s,
            max_bundle_bytes: self.max_bundle_bytes,
            pipeline: self.pipeline,
            net,
        })
    }
}

fn main() -> ExitCode {
    let result = Args::parse().options().and_then(|options| {
        suit::run(&options, &mut |line| println!("{line}"), &mut |warning| {
            eprintln!("{warning}")
        })
    });
    match result {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::FAILURE,
        // The bridge's errors quote their causes in their own message.
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
