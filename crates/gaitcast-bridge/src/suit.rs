//! The suit program: what runs on a suit, from its settings to its last summary line.
//!
//! [`run`] starts a [`SuitNode`] (trusted keys, state folder, zenoh endpoints), then either
//! serves model updates (for `for_s` seconds, or forever), or waits for a model and feeds the
//! pipeline from a recorded dataset (`replay`) or from the suit's `imu` key, and reports what
//! it did. The standalone `gaitcast-suit` binary and `gaitcast suit` both call it with the
//! same settings, so the program a suit runs and the one the lab tests are one.
//!
//! Lines meant for the operator go to the caller's `say`; the binaries print them.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use gaitcast_data::Dataset;
use gaitcast_suit::{PipelineConfig, samples_from_sequence};

use crate::bundle::{Contract, DEFAULT_MAX_BYTES, Policy};
use crate::error::{BridgeError, Result};
use crate::keys::{SuitKey, TrustStore};
use crate::net::{Access, NetConfig, Security};
use crate::node::{NodeConfig, Pace, SuitNode};
use gaitcast_bundle::{SignedDoc, TlsIdentity};

/// How long a suit in root mode may go without a valid timestamp statement by default.
pub const DEFAULT_FRESHNESS_WINDOW: Duration = Duration::from_secs(24 * 3600);

/// How long the IMU input waits for a sample before it ends.
pub const IMU_IDLE: Duration = Duration::from_secs(10);

/// The suit program's settings (the flags of `gaitcast-suit` and `gaitcast suit`).
#[derive(Clone, Debug, PartialEq)]
pub struct SuitOptions {
    /// The device name (its zenoh keys are `gaitcast/suits/<device>/…`).
    pub device: String,
    /// Public keys, or folders of `.pub` files, whose bundles the suit accepts.
    pub trust: Vec<PathBuf>,
    /// The root the suit is enrolled with (`registry/trust/roots/<n>.json` of the lab, copied
    /// to the suit): root mode, in which `trust` is not read.
    pub root: Option<PathBuf>,
    /// Root mode: how long the suit may go without a valid timestamp statement before it
    /// reports itself stale (`None`: never).
    pub freshness_window: Option<Duration>,
    /// The suit's own secret key (`gaitcast keys generate --suit <device>`), which signs its
    /// acks; `None`: acks go unsigned and the lab never records them as accepted.
    pub key: Option<PathBuf>,
    /// Where the suit keeps its accepted models; `None`: [`default_state`].
    pub state: Option<PathBuf>,
    /// A canonical dataset folder replayed as the IMU input.
    pub replay: Option<PathBuf>,
    /// With `replay`: only these sequences.
    pub sequences: Vec<String>,
    /// With `replay`: every sequence of this user.
    pub user: Option<String>,
    /// Read IMU samples from the suit's `imu` key instead.
    pub imu: bool,
    /// With `imu`: the rate the IMU publishes at, when it is not the model's; samples are then
    /// resampled causally to the model's rate (`None`: they arrive at the model's rate).
    pub imu_rate_hz: Option<f64>,
    /// How replayed samples are paced (IMU input is never paced).
    pub pace: Pace,
    /// Seconds to wait for a model before the input starts.
    pub wait_model_s: f64,
    /// Without input: serve model updates for this many seconds (`None`: forever).
    pub for_s: Option<f64>,
    /// The largest bundle the suit accepts, in bytes.
    pub max_bundle_bytes: usize,
    /// The pipeline settings file (YAML with `phase:` and `reference:`).
    pub pipeline: Option<PathBuf>,
    pub net: NetConfig,
    /// The suit's TLS identity (the lab's CA, the suit's certificate and key) for `tls/`
    /// endpoints; with it the session also runs the suit's access control
    /// ([`Access::Suit`]).
    pub tls: Option<TlsIdentity>,
    /// Accept `tcp/` endpoints off loopback (warned about at every start).
    pub insecure_plain_tcp: bool,
}

impl SuitOptions {
    /// The defaults of the flags, for `device`.
    pub fn new(device: impl Into<String>) -> Self {
        Self {
            device: device.into(),
            trust: vec![PathBuf::from(
                gaitcast_layout::KeysLayout::DEFAULT_LAB_PUBLIC,
            )],
            root: None,
            freshness_window: Some(DEFAULT_FRESHNESS_WINDOW),
            key: None,
            state: None,
            replay: None,
            sequences: Vec::new(),
            user: None,
            imu: false,
            imu_rate_hz: None,
            pace: Pace::RealTime(1.0),
            wait_model_s: 30.0,
            for_s: None,
            max_bundle_bytes: DEFAULT_MAX_BYTES,
            pipeline: None,
            net: NetConfig::suit(),
            tls: None,
            insecure_plain_tcp: false,
        }
    }

    /// The session's security: TLS with the suit's access control when an identity is given.
    pub fn security(&self) -> Security {
        Security {
            tls: self.tls.clone(),
            access: self.tls.as_ref().map(|_| Access::Suit {
                device: self.device.clone(),
            }),
            insecure_plain_tcp: self.insecure_plain_tcp,
            crl: None,
        }
    }
}

/// A suit's default state folder: `.gaitcast-suit/<device>`.
pub fn default_state(device: &str) -> PathBuf {
    PathBuf::from(".gaitcast-suit").join(device)
}

/// `max` (as fast as possible), `real` (the data rate) or a positive speed-up factor.
pub fn parse_pace(text: &str) -> Result<Pace> {
    Ok(match text {
        "max" => Pace::Max,
        "real" => Pace::RealTime(1.0),
        other => match other.parse::<f64>() {
            Ok(f) if f.is_finite() && f > 0.0 => Pace::RealTime(f),
            _ => {
                return Err(BridgeError::Usage(format!(
                    "--pace {other:?}: use max, real or a positive factor"
                )));
            }
        },
    })
}

/// A freshness window: `none` (never stale) or a whole number with `s`, `m`, `h` or `d`
/// (`90s`, `30m`, `24h`, `7d`), above 0.
pub fn parse_window(text: &str) -> Result<Option<Duration>> {
    let text = text.trim();
    if text == "none" {
        return Ok(None);
    }
    let seconds = unit_seconds(text).filter(|&s| s > 0).ok_or_else(|| {
        BridgeError::Usage(format!(
            "--freshness-window {text:?}: use none or a whole number with s, m, h or d \
                 (e.g. 24h)"
        ))
    })?;
    Ok(Some(Duration::from_secs(seconds)))
}

/// A whole number with `s`, `m`, `h` or `d` (`90s`, `30m`, `12h`, `7d`) in seconds; `None`
/// for anything else or an overflow. The one reading of such a span (`--valid-for`,
/// `--freshness-window`).
pub fn unit_seconds(text: &str) -> Option<u64> {
    let text = text.trim();
    let (number, unit) = text.split_at(text.len().saturating_sub(1));
    let scale = match unit {
        "s" => 1,
        "m" => 60,
        "h" => 3600,
        "d" => 86_400,
        _ => return None,
    };
    number.parse::<u64>().ok()?.checked_mul(scale)
}

/// The pipeline settings in `path` (YAML with `phase:` and `reference:`), checked; the
/// defaults without a file.
pub fn load_pipeline_config(path: Option<&Path>) -> Result<PipelineConfig> {
    let Some(path) = path else {
        return Ok(PipelineConfig::default());
    };
    let text = std::fs::read_to_string(path).map_err(BridgeError::io(path, "read"))?;
    let config: PipelineConfig = serde_yaml::from_str(&text).map_err(|e| BridgeError::Message {
        what: path.display().to_string(),
        message: e.to_string(),
    })?;
    config.check().map_err(|e| BridgeError::Message {
        what: format!("{}: invalid pipeline settings", path.display()),
        message: e.to_string(),
    })?;
    Ok(config)
}

/// Runs the suit program; true when it did what it was asked. It prints nothing: `say` gets
/// what it reports (the suit program prints it on stdout), `warn` what deserves a warning (the
/// node's [`SuitNode::warnings`]: on stderr).
pub fn run(
    options: &SuitOptions,
    say: &mut dyn FnMut(&str),
    warn: &mut dyn FnMut(&str),
) -> Result<bool> {
    let device = &options.device;
    let root = options
        .root
        .as_deref()
        .map(|path| -> Result<SignedDoc> {
            let bytes = std::fs::read(path).map_err(BridgeError::io(path, "read the root"))?;
            SignedDoc::from_json(&bytes).map_err(|message| BridgeError::Message {
                what: format!("{}: not a root document", path.display()),
                message,
            })
        })
        .transpose()?;
    // Root mode reads no trusted key files: the root names the publishing keys.
    let trust = match &root {
        Some(_) => TrustStore::default(),
        None => TrustStore::read(&options.trust)?,
    };
    let identity = options.key.as_deref().map(SuitKey::read).transpose()?;
    let state = options
        .state
        .clone()
        .unwrap_or_else(|| default_state(device));
    let net = &options.net;
    let security = options.security();
    // Before anything is loaded: a refused endpoint says so at once.
    net.check_with(&security)?;
    let node = SuitNode::start(NodeConfig {
        device: device.clone(),
        net: net.clone(),
        security: security.clone(),
        policy: Policy {
            trust: trust.clone(),
            contract: Contract::default(),
            max_bytes: options.max_bundle_bytes,
        },
        state_dir: state.clone(),
        pipeline: load_pipeline_config(options.pipeline.as_deref())?,
        identity: identity.clone(),
        root,
        freshness_window: options.freshness_window,
    })?;
    for warning in node.warnings() {
        warn(warning);
    }
    let signing = match &identity {
        Some(key) => format!("acks and status signed by suit key {}", key.id()),
        None => "acks UNSIGNED (no --key): the lab records none of them as accepted".to_string(),
    };
    let transport = match &security.tls {
        Some(tls) => format!(
            "TLS as {} (CA {}), access control on",
            gaitcast_bundle::tls::suit_common_name(device),
            tls.ca.display()
        ),
        None => "no TLS".to_string(),
    };
    let trusting = match node.status().root_version {
        Some(v) => format!(
            "root v{v} (freshness window {})",
            options
                .freshness_window
                .map_or("none".to_string(), |w| format!("{} s", w.as_secs()))
        ),
        None => trust.ids().join(", "),
    };
    say(&format!(
        "suit {device}: trusting {trusting}, {signing}, {transport}, state {}, listen {:?}, connect {:?}, \
         serving {}",
        state.display(),
        net.listen,
        net.connect,
        node.serving().as_deref().unwrap_or("nothing yet")
    ));
    if options.replay.is_none() && !options.imu {
        serve_updates(&node, options.for_s, say);
        return Ok(true);
    }
    let waited = Instant::now();
    while node.serving().is_none() && waited.elapsed().as_secs_f64() < options.wait_model_s {
        std::thread::sleep(Duration::from_millis(50));
    }
    let Some(model) = node.serving() else {
        return Err(BridgeError::Message {
            what: format!("suit {device}"),
            message: format!(
                "no model within {} s (publish one with `gaitcast publish`)",
                options.wait_model_s
            ),
        });
    };
    say(&format!("suit {device}: serving {model}; input starts"));
    let summary = if let Some(dir) = &options.replay {
        let data = Dataset::open(dir)?;
        let entries = select_sequences(&data, &options.sequences, options.user.as_deref());
        if entries.is_empty() {
            return Err(BridgeError::Usage(format!(
                "{}: no sequence matches --sequence/--user",
                dir.display()
            )));
        }
        let mut samples = Vec::new();
        for e in &entries {
            let seq = data.load(e)?;
            samples.extend(samples_from_sequence(&seq, node.features())?);
        }
        say(&format!(
            "suit {device}: replaying {} sequences, {} samples ({:.0} s of data)",
            entries.len(),
            samples.len(),
            samples.len() as f64 / data.manifest.rate_hz
        ));
        node.run(samples, options.pace, |_| {})?
    } else {
        node.run(
            node.imu_samples_at(IMU_IDLE, options.imu_rate_hz)?,
            Pace::Max,
            |_| {},
        )?
    };
    say(&format!(
        "suit {device}: {} samples ({} without a model), {} steps (SA {}, LG {}, SD {}), {} model swaps, {:.1} s",
        summary.samples,
        summary.without_model,
        summary.steps,
        summary.step_classes[0],
        summary.step_classes[1],
        summary.step_classes[2],
        summary.swaps,
        summary.wall_s
    ));
    say(&format!(
        "suit {device}: latency per sample inside the runtime: mean {:.1} µs, p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs",
        summary.latency_mean_us,
        summary.latency_p50_us,
        summary.latency_p99_us,
        summary.latency_max_us
    ));
    Ok(true)
}

/// Serves model updates until `for_s` seconds pass (forever without), saying each change.
fn serve_updates(node: &SuitNode, for_s: Option<f64>, say: &mut dyn FnMut(&str)) {
    let deadline = for_s.map(|s| Instant::now() + Duration::from_secs_f64(s));
    let mut last = node.serving();
    while deadline.is_none_or(|d| Instant::now() < d) {
        std::thread::sleep(Duration::from_millis(100));
        let now = node.serving();
        if now != last {
            say(&format!(
                "suit {}: now serving {}",
                node.device(),
                now.as_deref().unwrap_or("nothing")
            ));
            last = now;
        }
    }
}

/// The sequences a replay feeds: the named ones, else every one of `user`, else the first.
fn select_sequences<'a>(
    data: &'a Dataset,
    sequences: &[String],
    user: Option<&str>,
) -> Vec<&'a gaitcast_data::manifest::SequenceEntry> {
    let all = data.manifest.sequences.iter();
    if !sequences.is_empty() {
        all.filter(|s| sequences.contains(&s.id)).collect()
    } else if let Some(user) = user {
        all.filter(|s| s.user == user).collect()
    } else {
        all.take(1).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pace_accepts_max_real_and_positive_factors_only() {
        assert_eq!(parse_pace("max").expect("max"), Pace::Max);
        assert_eq!(parse_pace("real").expect("real"), Pace::RealTime(1.0));
        assert_eq!(parse_pace("4").expect("4"), Pace::RealTime(4.0));
        for bad in ["0", "-1", "inf", "NaN", "fast"] {
            let e = parse_pace(bad).expect_err(bad);
            assert!(e.to_string().contains("--pace"), "{e}");
        }
    }

    #[test]
    fn pipeline_settings_name_their_file() {
        assert_eq!(
            load_pipeline_config(None).expect("defaults"),
            PipelineConfig::default()
        );
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("pipeline.yaml");
        std::fs::write(&path, "phase: {no-such-field: 1}\n").expect("write");
        let e = load_pipeline_config(Some(&path)).expect_err("unknown field");
        assert!(e.to_string().contains("pipeline.yaml"), "{e}");
        let e = load_pipeline_config(Some(&dir.path().join("none.yaml"))).expect_err("missing");
        assert!(e.to_string().contains("none.yaml: cannot read"), "{e}");
    }
}
