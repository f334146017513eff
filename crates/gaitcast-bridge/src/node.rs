//! The suit runtime's network side: a [`SuitNode`] receives bundles, verifies them, installs
//! them atomically and answers; it runs the streaming pipeline on samples and publishes steps.
//!
//! Bundles arrive on the suit's `model` key (a put, or the answer to the query the node sends
//! when it starts, which is how a suit that joins late gets its current model). A worker
//! thread verifies each one ([`bundle::verify`]) and, only when every check passes, commits the
//! unpacked model folder to `<state>/models/<sha16>/` (fsynced, renamed), points
//! `<state>/current.json` at it (an atomic, fsynced write) and swaps the in-memory model
//! pointer. Every path of the state folder comes from [`SuitLayout`], and a `current.json`
//! that names anything but a folder under `models/` is not followed. The inference loop
//! picks the new model up between two samples ([`Pipeline::swap_model`], history kept). On any
//! failure the node answers with the rejection and keeps serving what it served. A restarted
//! node reloads `current.json` and verifies its bundle again against its present trust store.
//!
//! Freshness: the node keeps the highest bundle sequence it accepted in
//! `<state>/sequence.json` (written atomically after the pointer; a restart takes the larger
//! of it and the restored bundle's own number) and refuses a bundle that is not for its
//! device, has expired, or whose sequence is not above that (`wrong-device`, `expired`,
//! `rollback`). The bytes of the bundle it serves, received again (the lab repeats a
//! publication until it is answered, and serves it to late joiners), are answered
//! `already-serving` without any check: nothing changes. A restored bundle is not checked
//! against the clock: a suit that reboots keeps assisting with its model after the model's
//! expiry, and only refuses expired *new* bundles. A suit upgraded from format version 1
//! finds its persisted bundle `unsupported-format`, starts without a model and asks the lab
//! for its current one, as a new suit does: the lab must publish (a v2 bundle) once.
//!
//! Status answers are signed too (when the node has its key), over every counter and the
//! `nonce` parameter of the query they answer ([`crate::ack::StatusClaim`]).
//!
//! Every ack names the sequence of the manifest it answers (when one could be read) and, when
//! the node has its own key ([`NodeConfig::identity`]), is signed by it over the device, the
//! bundle's sha256, that sequence and the answer ([`crate::ack`]), so the
//! lab can tell the suit's answer from anyone else's.
//!
//! The receive path is bounded: the session's zenoh `transport/link/rx/max_message_size` is
//! the bundle limit plus [`FRAME_SLACK`] (larger messages are dropped by zenoh before they
//! are reassembled), the subscriber checks a payload's size before copying or parsing it
//! (over the limit: counted as `oversized`, answered `oversized`), and bundles wait for the
//! worker in a queue of [`QUEUE_BUNDLES`]; what does not fit is dropped without an answer and
//! counted (`dropped` in the status). Memory held by the receive path is thus at most a few
//! bundles, whatever arrives.
//!
//! The node prints nothing: what its start had to say (the session's endpoint warnings, a
//! persisted model that was not restored and why) is in [`SuitNode::warnings`], for the
//! program to show.

use std::fs;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, mpsc};
use std::time::{Duration, Instant};

use gaitcast_layout::SuitLayout;
use gaitcast_suit::pipeline::{LegSample, Output, Pipeline, PipelineConfig, Sample};
use serde::{Deserialize, Serialize};
use zenoh::Wait;
use zenoh::pubsub::Subscriber;
use zenoh::query::Queryable;

use crate::bundle::{self, Manifest, Policy, Rejection};
use crate::error::{BridgeError, Result};
use crate::keys::SuitKey;
use crate::net::{Ack, ImuMessage, NetConfig, Security, StepMessage, SuitKeys, SuitStatus};

/// How long a query for the current bundle waits for answers.
const QUERY_TIMEOUT: Duration = Duration::from_secs(2);
/// How often a node that serves nothing asks again.
const QUERY_EVERY: Duration = Duration::from_secs(1);
/// Bundles waiting for the worker, at most (each at most the policy's `max_bytes`).
pub const QUEUE_BUNDLES: usize = 2;
/// What zenoh may receive beyond the bundle limit in one message (so that a bundle just over
/// the limit still reaches the node's own check and is answered `oversized`).
pub const FRAME_SLACK: usize = 64 << 10;

/// What the subscriber hands the worker.
enum Incoming {
    Bundle(Vec<u8>),
    /// A payload over the limit: its size and sha256 only, for the ack.
    Oversized {
        size: usize,
        sha256: String,
    },
}

/// How a suit node is set up.
#[derive(Clone, Debug)]
pub struct NodeConfig {
    pub device: String,
    pub net: NetConfig,
    /// TLS identity and access control of the node's session (default: none, loopback tcp
    /// only).
    pub security: Security,
    pub policy: Policy,
    /// Where accepted models are kept across restarts.
    pub state_dir: PathBuf,
    pub pipeline: PipelineConfig,
    /// The suit's own key, which signs every ack (`None`: acks go unsigned, and a lab that
    /// checks them records them `unverified-ack`, never `accepted`).
    pub identity: Option<SuitKey>,
}

/// A model the node serves.
#[derive(Debug)]
pub struct Installed {
    pub manifest: Manifest,
    pub model: gaitcast_models::TrainedModel,
    pub sha256: String,
    pub since: String,
}

#[derive(Default)]
struct Shared {
    current: Mutex<Option<Arc<Installed>>>,
    generation: AtomicU64,
    accepted: AtomicU64,
    rejected: AtomicU64,
    samples: AtomicU64,
    /// The highest sequence accepted; 0 while none was (the lab's numbers start at 1).
    highest: AtomicU64,
    /// Payloads over the bundle limit.
    oversized: AtomicU64,
    /// Payloads dropped because the queue was full.
    dropped: AtomicU64,
}

impl Shared {
    fn current(&self) -> Option<Arc<Installed>> {
        self.current.lock().map(|c| c.clone()).unwrap_or(None)
    }

    fn highest(&self) -> Option<u64> {
        Some(self.highest.load(Ordering::SeqCst)).filter(|&h| h > 0)
    }

    fn install(&self, installed: Installed) {
        if let Ok(mut current) = self.current.lock() {
            *current = Some(Arc::new(installed));
            self.generation.fetch_add(1, Ordering::SeqCst);
        }
    }
}

/// `<state>/current.json`: which model folder is current.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct CurrentFile {
    folder: String,
    sha256: String,
    model_id: String,
    since: String,
}

/// `<state>/sequence.json`: the highest sequence accepted.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SequenceFile {
    highest: u64,
    /// The bundle that carried it.
    bundle_sha256: String,
    at: String,
}

/// A running suit node.
pub struct SuitNode {
    keys: SuitKeys,
    session: zenoh::Session,
    shared: Arc<Shared>,
    pipeline: PipelineConfig,
    contract_features: Vec<String>,
    _model_sub: Subscriber<()>,
    _status: Queryable<()>,
    _worker: std::thread::JoinHandle<()>,
    /// What the start had to say ([`SuitNode::warnings`]).
    warnings: Vec<String>,
}

/// How samples are paced.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Pace {
    /// As fast as the pipeline goes.
    Max,
    /// At the data rate times this factor (1.0: real time).
    RealTime(f64),
}

/// What a run of the inference loop did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunSummary {
    pub samples: u64,
    /// Samples that arrived while no model was installed (no assistance then).
    pub without_model: u64,
    pub steps: u64,
    /// Model swaps during the run.
    pub swaps: u64,
    /// Inside-the-runtime latency per sample (pipeline push), microseconds.
    pub latency_mean_us: f64,
    pub latency_p50_us: f64,
    pub latency_p99_us: f64,
    pub latency_max_us: f64,
    /// Step classes counted in [`gaitcast_data::Class::ALL`] order.
    pub step_classes: [u64; 3],
    pub wall_s: f64,
}

impl SuitNode {
    /// Opens the session, restores the persisted model (if it still verifies), subscribes to
    /// bundles, answers status queries and asks the lab for the current bundle. What deserves
    /// a warning on the way is in [`warnings`](Self::warnings).
    pub fn start(config: NodeConfig) -> Result<Self> {
        let keys = SuitKeys::new(&config.device)?;
        fs::create_dir_all(&config.state_dir).map_err(BridgeError::io(
            &config.state_dir,
            "create the suit's state folder",
        ))?;
        let shared = Arc::new(Shared::default());
        let layout = SuitLayout::new(&config.state_dir);
        let persisted = fs::read(layout.sequence())
            .ok()
            .and_then(|b| serde_json::from_slice::<SequenceFile>(&b).ok())
            .map_or(0, |s| s.highest);
        shared.highest.store(persisted, Ordering::SeqCst);
        let mut warnings = Vec::new();
        if let Some(installed) = restore(&layout, &config.policy, keys.device(), &mut warnings) {
            shared
                .highest
                .fetch_max(installed.manifest.sequence, Ordering::SeqCst);
            shared.install(installed);
        }
        let max_bytes = config.policy.max_bytes;
        let session = config.net.open_secure(
            &config.security,
            Some(max_bytes.saturating_add(FRAME_SLACK)),
        )?;
        warnings.extend(config.net.warnings(&config.security));

        let (tx, rx) = mpsc::sync_channel::<Incoming>(QUEUE_BUNDLES);
        let worker = {
            let (session, shared, keys) = (session.clone(), shared.clone(), keys.clone());
            let policy = config.policy.clone();
            let identity = config.identity.clone();
            std::thread::Builder::new()
                .name(format!("suit-{}-bundles", keys.device()))
                .spawn(move || {
                    for incoming in rx {
                        let mut ack = match incoming {
                            Incoming::Bundle(bytes) => {
                                handle_bundle(&bytes, &policy, &layout, &shared, keys.device())
                            }
                            Incoming::Oversized { size, sha256 } => {
                                oversized_ack(size, sha256, &policy, &shared, keys.device())
                            }
                        };
                        if let Some(identity) = &identity {
                            ack.sign(identity);
                        }
                        if let Ok(json) = serde_json::to_vec(&ack) {
                            let _ = session.put(keys.ack(), json).wait();
                        }
                    }
                })
                .map_err(BridgeError::io(
                    &config.state_dir,
                    "start the bundle worker",
                ))?
        };
        let sub_tx = tx.clone();
        let sub_shared = shared.clone();
        let model_sub = session
            .declare_subscriber(keys.model())
            .callback(move |sample| {
                // The size first, before any copy or parse; then a queue that never waits.
                let payload = sample.payload();
                let incoming = if payload.len() > max_bytes {
                    sub_shared.oversized.fetch_add(1, Ordering::Relaxed);
                    sub_shared.rejected.fetch_add(1, Ordering::Relaxed);
                    Incoming::Oversized {
                        size: payload.len(),
                        sha256: bundle::sha256_hex_of_parts(payload.slices()),
                    }
                } else {
                    Incoming::Bundle(payload.to_bytes().into_owned())
                };
                if let Err(mpsc::TrySendError::Full(_)) = sub_tx.try_send(incoming) {
                    sub_shared.dropped.fetch_add(1, Ordering::Relaxed);
                }
            })
            .wait()
            .map_err(BridgeError::zenoh(format!("subscribe to {}", keys.model())))?;
        let status = {
            let (shared, device, key) = (shared.clone(), keys.device().to_string(), keys.status());
            let identity = config.identity.clone();
            session
                .declare_queryable(keys.status())
                .callback(move |query| {
                    let mut status = status_of(&shared, &device);
                    // The asker's nonce goes into the signed claim, so an answer captured
                    // earlier does not pass for a fresh one; only short hex is echoed.
                    status.nonce = query
                        .parameters()
                        .get("nonce")
                        .filter(|n| {
                            n.len() <= crate::net::MAX_NONCE_LEN
                                && n.chars().all(|c| c.is_ascii_hexdigit())
                        })
                        .map(str::to_string);
                    if let Some(identity) = &identity {
                        status.sign(identity);
                    }
                    if let Ok(json) = serde_json::to_vec(&status) {
                        let _ = query.reply(&key, json).wait();
                    }
                })
                .wait()
                .map_err(BridgeError::zenoh(format!("declare {}", keys.status())))?
        };
        // A late joiner asks for its current bundle; the answer goes through the same worker.
        // It asks once, and again every second while it serves nothing (the lab may not be
        // reachable yet); the thread ends with the node.
        {
            let (session, key) = (session.clone(), keys.model());
            let shared = Arc::downgrade(&shared);
            std::thread::spawn(move || {
                loop {
                    if let Ok(replies) = session.get(&key).timeout(QUERY_TIMEOUT).wait() {
                        while let Ok(reply) = replies.recv() {
                            // The node's own question: its answers wait for room in the queue.
                            if let Ok(sample) = reply.result()
                                && sample.payload().len() <= max_bytes
                            {
                                let bytes = sample.payload().to_bytes().into_owned();
                                let _ = tx.send(Incoming::Bundle(bytes));
                            }
                        }
                    }
                    std::thread::sleep(QUERY_EVERY);
                    match shared.upgrade() {
                        Some(shared) if shared.current().is_none() => continue,
                        _ => break,
                    }
                }
            });
        }
        Ok(Self {
            keys,
            session,
            shared,
            pipeline: config.pipeline,
            contract_features: config.policy.contract.features.clone(),
            _model_sub: model_sub,
            _status: status,
            _worker: worker,
            warnings,
        })
    }

    pub fn device(&self) -> &str {
        self.keys.device()
    }

    /// The model served now.
    pub fn current(&self) -> Option<Arc<Installed>> {
        self.shared.current()
    }

    /// The model id served now.
    pub fn serving(&self) -> Option<String> {
        self.current().map(|i| i.manifest.model_id.clone())
    }

    pub fn status(&self) -> SuitStatus {
        status_of(&self.shared, self.keys.device())
    }

    /// Waits until the node serves `model_id` (or `timeout` passes); true if it does.
    pub fn wait_for_model(&self, model_id: &str, timeout: Duration) -> bool {
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            if self.serving().as_deref() == Some(model_id) {
                return true;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        self.serving().as_deref() == Some(model_id)
    }

    /// The feature order samples must carry (the suit's input contract).
    pub fn features(&self) -> &[String] {
        &self.contract_features
    }

    /// What the start had to say, oldest first: why a persisted model was not restored, and
    /// the session's endpoint warnings ([`NetConfig::warnings`]). The node prints nothing; a
    /// program shows these (the suit program on stderr).
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// Runs the pipeline over `samples`, publishing each classified step on the modes key;
    /// `on_output` sees every output. Models installed meanwhile take over between samples.
    pub fn run(
        &self,
        samples: impl IntoIterator<Item = Sample>,
        pace: Pace,
        mut on_output: impl FnMut(&Output),
    ) -> Result<RunSummary> {
        let start = Instant::now();
        let rate = self.current().map_or(30.0, |i| i.manifest.rate_hz);
        let mut summary = RunSummary::default();
        let mut latencies = Vec::new();
        let mut active: Option<(u64, Pipeline, Arc<Installed>)> = None;
        for (k, sample) in samples.into_iter().enumerate() {
            if let Pace::RealTime(factor) = pace {
                let due = start + Duration::from_secs_f64(k as f64 / (rate * factor));
                if let Some(wait) = due.checked_duration_since(Instant::now()) {
                    std::thread::sleep(wait);
                }
            }
            let generation = self.shared.generation.load(Ordering::SeqCst);
            if active.as_ref().is_none_or(|(g, _, _)| *g != generation)
                && let Some(installed) = self.shared.current()
            {
                active = Some(match active.take() {
                    Some((_, mut pipeline, _)) => {
                        pipeline.swap_model(&installed.model)?;
                        summary.swaps += 1;
                        (generation, pipeline, installed)
                    }
                    None => (
                        generation,
                        Pipeline::new(&installed.model, self.pipeline.clone())?,
                        installed,
                    ),
                });
            }
            summary.samples += 1;
            self.shared.samples.fetch_add(1, Ordering::Relaxed);
            let Some((_, pipeline, installed)) = active.as_mut() else {
                summary.without_model += 1;
                continue;
            };
            let t0 = Instant::now();
            let out = pipeline.push(&sample)?;
            latencies.push(t0.elapsed().as_secs_f64() * 1e6);
            for step in &out.steps {
                summary.steps += 1;
                summary.step_classes[step.class.index()] += 1;
                let message = StepMessage {
                    device: self.keys.device().to_string(),
                    model_id: installed.manifest.model_id.clone(),
                    k: step.detected_at,
                    leg: step.leg.name().to_string(),
                    t1: step.t1,
                    t2: step.t2,
                    t3: step.t3,
                    class: step.class.name().to_string(),
                    probs: step.probs.to_vec(),
                    gain: self.pipeline.reference.gains.of(step.class) as f32,
                };
                if let Ok(json) = serde_json::to_vec(&message) {
                    self.session
                        .put(self.keys.modes(), json)
                        .wait()
                        .map_err(BridgeError::zenoh(format!("put {}", self.keys.modes())))?;
                }
            }
            on_output(&out);
        }
        summary.wall_s = start.elapsed().as_secs_f64();
        fill_latency(&mut summary, latencies);
        Ok(summary)
    }

    /// IMU samples from the suit's `imu` key, for [`run`](Self::run): yields until `idle`
    /// passes without a sample. Messages that lack a contract feature are skipped.
    pub fn imu_samples(&self, idle: Duration) -> Result<impl Iterator<Item = Sample> + use<>> {
        self.imu_samples_at(idle, None)
    }

    /// [`Self::imu_samples`] for an IMU that publishes at `rate_in` Hz instead of the model's
    /// rate: every channel goes through a [`ImuResampler`] (the causal anti-alias filter and
    /// resampler the causal import uses), so the pipeline sees samples at the model's rate that
    /// depend only on samples at or before their time. `None`: samples arrive at the model's
    /// rate and pass as they are.
    pub fn imu_samples_at(
        &self,
        idle: Duration,
        rate_in: Option<f64>,
    ) -> Result<impl Iterator<Item = Sample> + use<>> {
        let rate_out = self.current().map_or(30.0, |i| i.manifest.rate_hz);
        let mut resampler = match rate_in {
            Some(rate) if (rate - rate_out).abs() > 1e-9 => {
                Some(ImuResampler::new(rate, rate_out)?)
            }
            _ => None,
        };
        let sub = self
            .session
            .declare_subscriber(self.keys.imu())
            .wait()
            .map_err(BridgeError::zenoh(format!(
                "subscribe to {}",
                self.keys.imu()
            )))?;
        let features = self.contract_features.clone();
        Ok(std::iter::from_fn(move || {
            loop {
                let sample = sub.recv_timeout(idle).ok().flatten()?;
                let Ok(msg) = serde_json::from_slice::<ImuMessage>(&sample.payload().to_bytes())
                else {
                    continue;
                };
                let msg = match &mut resampler {
                    Some(r) => match r.push(&msg) {
                        Some(resampled) => resampled,
                        None => continue,
                    },
                    None => msg,
                };
                if let Some(s) = sample_from_imu(&msg, &features) {
                    return Some(s);
                }
            }
        }))
    }
}

/// Causal resampling of a live IMU stream, channel by channel: one
/// [`gaitcast_data::signal::CausalResampler`] per value name, fed one message at a time; a
/// message at the output rate comes out whenever an output instant is reached. A channel that
/// first appears later starts its own filter then.
///
/// A thigh that sends its raw sensor (`{side}_thigh_acc_x`, `{side}_thigh_acc_z`,
/// `{side}_thigh_gyro_y`, in the sensor's units: LSB) goes through the causal import's own chain
/// instead ([`gaitcast_data::live::ThighChain`]: tilt, complementary filter, resampler), which
/// gives `{side}_thigh_angle` and `{side}_thigh_velocity` exactly as the import computes them
/// (test `raw_thigh_channels_give_the_causal_imports_columns`).
#[derive(Debug)]
pub struct ImuResampler {
    rate_in: f64,
    rate_out: f64,
    channels: std::collections::BTreeMap<String, gaitcast_data::signal::CausalResampler>,
    thighs: std::collections::BTreeMap<&'static str, gaitcast_data::live::ThighChain>,
}

/// The thighs whose raw channels [`ImuResampler`] fuses.
const SIDES: [&str; 2] = ["left", "right"];
/// The raw channels of one thigh, after `{side}_thigh_`.
const RAW_AXES: [&str; 3] = ["acc_x", "acc_z", "gyro_y"];

impl ImuResampler {
    /// From `rate_in` Hz to `rate_out` Hz (`rate_out <= rate_in`); raw thigh gyroscopes at
    /// HuGaDB's scale ([`GYRO_DPS_PER_LSB`]).
    pub fn new(rate_in: f64, rate_out: f64) -> Result<Self> {
        // Checked once here, so that `push` cannot fail.
        gaitcast_data::signal::CausalResampler::new(rate_in, rate_out)
            .map_err(|e| BridgeError::Usage(format!("--imu-rate-hz {rate_in}: {e}")))?;
        Ok(Self {
            rate_in,
            rate_out,
            channels: std::collections::BTreeMap::new(),
            thighs: std::collections::BTreeMap::new(),
        })
    }

    /// Feeds one input message; the resampled message when an output instant was reached.
    pub fn push(&mut self, msg: &ImuMessage) -> Option<ImuMessage> {
        let mut out = std::collections::BTreeMap::new();
        let mut due = false;
        let mut raw_names = std::collections::BTreeSet::new();
        for side in SIDES {
            let names = RAW_AXES.map(|axis| format!("{side}_thigh_{axis}"));
            let Some([x, z, g]) = names
                .iter()
                .map(|n| msg.values.get(n).map(|v| f64::from(*v)))
                .collect::<Option<Vec<f64>>>()
                .and_then(|v| <[f64; 3]>::try_from(v).ok())
            else {
                continue;
            };
            raw_names.extend(names);
            let (rate_in, rate_out) = (self.rate_in, self.rate_out);
            let chain = self.thighs.entry(side).or_insert_with(|| {
                gaitcast_data::live::ThighChain::new(rate_in, rate_out, ALPHA, GYRO_DPS_PER_LSB)
                    .expect("rates checked in ImuResampler::new; the filter settings are fixed")
            });
            if let Some((angle, velocity)) = chain.push(x, z, g) {
                out.insert(format!("{side}_thigh_angle"), angle as f32);
                out.insert(format!("{side}_thigh_velocity"), velocity as f32);
                due = true;
            }
        }
        for (name, value) in &msg.values {
            if raw_names.contains(name) {
                continue;
            }
            let channel = self.channels.entry(name.clone()).or_insert_with(|| {
                gaitcast_data::signal::CausalResampler::new(self.rate_in, self.rate_out)
                    .expect("rates checked in ImuResampler::new")
            });
            if let Some(y) = channel.push(f64::from(*value)) {
                out.entry(name.clone()).or_insert(y as f32);
                due = true;
            }
        }
        due.then_some(ImuMessage { values: out })
    }
}

/// The complementary filter's gyroscope weight: the import's ([`gaitcast_data::hugadb::ImportOptions`]).
const ALPHA: f64 = 0.98;

/// The raw thigh gyroscope's scale: HuGaDB's sensor (16.4 LSB per °/s).
const GYRO_DPS_PER_LSB: f64 = 1.0 / gaitcast_data::hugadb::GYRO_LSB_PER_DPS;

/// A pipeline sample from an IMU message (`None` when a contract feature is missing).
pub fn sample_from_imu(msg: &ImuMessage, features: &[String]) -> Option<Sample> {
    let values = &msg.values;
    let leg = |side: &str| -> Option<LegSample> {
        Some(LegSample {
            angle_deg: *values.get(&format!("{side}_thigh_angle"))?,
            velocity_dps: values.get(&format!("{side}_thigh_velocity")).copied(),
        })
    };
    Some(Sample {
        features: features
            .iter()
            .map(|f| values.get(f).copied())
            .collect::<Option<Vec<f32>>>()?,
        left: leg("left")?,
        right: leg("right")?,
    })
}

fn status_of(shared: &Shared, device: &str) -> SuitStatus {
    let current = shared.current();
    SuitStatus {
        device: device.to_string(),
        model_id: current.as_ref().map(|i| i.manifest.model_id.clone()),
        bundle_sha256: current.as_ref().map(|i| i.sha256.clone()),
        since: current.as_ref().map(|i| i.since.clone()),
        accepted: shared.accepted.load(Ordering::Relaxed),
        rejected: shared.rejected.load(Ordering::Relaxed),
        samples: shared.samples.load(Ordering::Relaxed),
        highest_sequence: shared.highest(),
        oversized: shared.oversized.load(Ordering::Relaxed),
        dropped: shared.dropped.load(Ordering::Relaxed),
        nonce: None,
        key_id: None,
        signature: None,
    }
}

fn fill_latency(summary: &mut RunSummary, mut us: Vec<f64>) {
    if us.is_empty() {
        return;
    }
    us.sort_by(f64::total_cmp);
    let at = |q: f64| us[((us.len() - 1) as f64 * q).round() as usize];
    summary.latency_mean_us = us.iter().sum::<f64>() / us.len() as f64;
    summary.latency_p50_us = at(0.5);
    summary.latency_p99_us = at(0.99);
    summary.latency_max_us = at(1.0);
}

/// Verifies and installs one bundle; the ack says what happened.
fn handle_bundle(
    bytes: &[u8],
    policy: &Policy,
    state: &SuitLayout,
    shared: &Shared,
    device: &str,
) -> Ack {
    let sha256 = bundle::sha256_hex(bytes);
    // The subscriber already refused oversized payloads; a payload reaching here is in size.
    let claimed = (bytes.len() <= policy.max_bytes)
        .then(|| bundle::peek(bytes).ok())
        .flatten();
    let mut ack = Ack {
        device: device.to_string(),
        bundle_sha256: sha256.clone(),
        model_id: claimed.as_ref().map(|m| m.model_id.clone()),
        accepted: true,
        code: "already-serving".into(),
        reason: String::new(),
        serving: None,
        at: gaitcast_layout::now_rfc3339(),
        sequence: claimed.as_ref().map(|m| m.sequence),
        key_id: None,
        signature: None,
    };
    let current = shared.current();
    if current.as_ref().is_some_and(|c| c.sha256 == sha256) {
        ack.reason = "this bundle is the one served".into();
    } else {
        let freshness = bundle::Freshness::now(device, shared.highest());
        match install(bytes, policy, &freshness, state, current.as_deref()) {
            Ok(InstallOutcome::New(installed)) => {
                shared
                    .highest
                    .fetch_max(installed.manifest.sequence, Ordering::SeqCst);
                ack.code = "accepted".into();
                ack.reason = format!(
                    "verified (key {}, test input within {:.0e}) and installed",
                    installed.manifest.key_id,
                    bundle::TEST_TOLERANCE
                );
                shared.install(*installed);
                shared.accepted.fetch_add(1, Ordering::Relaxed);
            }
            Ok(InstallOutcome::Same { sequence }) => {
                shared.highest.fetch_max(sequence, Ordering::SeqCst);
                ack.reason =
                    format!("verified (sequence {sequence}); the same model is already served");
            }
            Err(rejection) => {
                shared.rejected.fetch_add(1, Ordering::Relaxed);
                ack.accepted = false;
                ack.code = rejection.code().into();
                ack.reason = rejection.to_string();
            }
        }
    }
    ack.serving = shared.current().map(|c| c.manifest.model_id.clone());
    ack
}

/// The answer to a payload over the limit, which was never copied or parsed.
fn oversized_ack(
    size: usize,
    sha256: String,
    policy: &Policy,
    shared: &Shared,
    device: &str,
) -> Ack {
    // Counted as rejected by the subscriber, whether or not this answer found room.
    let rejection = Rejection::Oversized {
        size,
        limit: policy.max_bytes,
    };
    Ack {
        device: device.to_string(),
        bundle_sha256: sha256,
        model_id: None,
        accepted: false,
        code: rejection.code().into(),
        reason: rejection.to_string(),
        serving: shared.current().map(|c| c.manifest.model_id.clone()),
        at: gaitcast_layout::now_rfc3339(),
        sequence: None,
        key_id: None,
        signature: None,
    }
}

/// What [`install`] did with a bundle that verified.
enum InstallOutcome {
    /// A new model, persisted and to be swapped in.
    New(Box<Installed>),
    /// A newer bundle of the model already served: only its sequence was recorded.
    Same { sequence: u64 },
}

/// Records `sequence` as the highest accepted (atomically, after the pointer it belongs to).
fn persist_sequence(state: &SuitLayout, sequence: u64, sha256: &str) -> Result<(), Rejection> {
    let persist =
        |e: &dyn std::fmt::Display| Rejection::Load(format!("persisting the sequence number: {e}"));
    let file = SequenceFile {
        highest: sequence,
        bundle_sha256: sha256.to_string(),
        at: gaitcast_layout::now_rfc3339(),
    };
    let json = serde_json::to_vec_pretty(&file).map_err(|e| persist(&e))?;
    gaitcast_layout::fs::write_atomic(&state.sequence(), &json).map_err(|e| persist(&e))
}

/// Verifies `bytes` and persists the model and its sequence.
fn install(
    bytes: &[u8],
    policy: &Policy,
    freshness: &bundle::Freshness,
    state: &SuitLayout,
    current: Option<&Installed>,
) -> Result<InstallOutcome, Rejection> {
    let sha = bundle::sha256_hex(bytes);
    let staging = state.staging(&sha[..16]);
    let _ = fs::remove_dir_all(&staging);
    let verified = match bundle::verify(bytes, policy, freshness, &staging) {
        Ok(v) => v,
        Err(e) => {
            let _ = fs::remove_dir_all(&staging);
            return Err(e);
        }
    };
    if current.is_some_and(|c| {
        c.manifest.model_id == verified.manifest.model_id
            && c.manifest.weights_sha256 == verified.manifest.weights_sha256
    }) {
        let _ = fs::remove_dir_all(&staging);
        persist_sequence(state, verified.manifest.sequence, &sha)?;
        return Ok(InstallOutcome::Same {
            sequence: verified.manifest.sequence,
        });
    }
    let persist = |e: &dyn std::fmt::Display| Rejection::Load(format!("persisting the model: {e}"));
    let folder = SuitLayout::model_folder(&sha);
    let dir = state
        .resolve_model_folder(&folder)
        .ok_or_else(|| persist(&format!("{folder}: not a model folder name")))?;
    let _ = fs::remove_dir_all(&dir);
    gaitcast_layout::fs::create_dir_all(&state.models()).map_err(|e| persist(&e))?;
    fs::write(staging.join(SuitLayout::BUNDLE_FILE), bytes).map_err(|e| persist(&e))?;
    gaitcast_layout::fs::commit_dir(&staging, &dir).map_err(|e| persist(&e))?;
    let since = gaitcast_layout::now_rfc3339();
    let pointer = CurrentFile {
        folder,
        sha256: sha.clone(),
        model_id: verified.manifest.model_id.clone(),
        since: since.clone(),
    };
    let json = serde_json::to_vec_pretty(&pointer).map_err(|e| persist(&e))?;
    gaitcast_layout::fs::write_atomic(&state.current(), &json).map_err(|e| persist(&e))?;
    // After the pointer: a crash between the two leaves the old number, and a restart takes
    // the larger of it and the pointed bundle's own.
    persist_sequence(state, verified.manifest.sequence, &sha)?;
    // The model was loaded from the staging folder; its weights are in memory, so the move
    // does not disturb it.
    Ok(InstallOutcome::New(Box::new(Installed {
        manifest: verified.manifest,
        model: verified.model,
        sha256: sha,
        since,
    })))
}

/// The model `current.json` points at, verified again; `None` when there is none, the pointer
/// names a folder outside `models/` (said in `warnings`), or it no longer passes (said too).
fn restore(
    state: &SuitLayout,
    policy: &Policy,
    device: &str,
    warnings: &mut Vec<String>,
) -> Option<Installed> {
    let text = fs::read_to_string(state.current()).ok()?;
    let pointer: CurrentFile = serde_json::from_str(&text).ok()?;
    let Some(folder) = state.resolve_model_folder(&pointer.folder) else {
        warnings.push(format!(
            "suit: {} points at {:?}, which is not a folder under {}/; starting without a model",
            state.current().display(),
            pointer.folder,
            SuitLayout::MODELS_DIR
        ));
        return None;
    };
    let bytes = fs::read(folder.join(SuitLayout::BUNDLE_FILE)).ok()?;
    let staging = state.staging("restore");
    let _ = fs::remove_dir_all(&staging);
    // Its own bundle again: no sequence to be above, no clock (see the module docs).
    let freshness = bundle::Freshness {
        device: device.to_string(),
        highest: None,
        now_unix: None,
    };
    let result = bundle::verify(&bytes, policy, &freshness, &staging);
    let _ = fs::remove_dir_all(&staging);
    match result {
        Ok(v) => Some(Installed {
            manifest: v.manifest,
            model: v.model,
            sha256: v.sha256,
            since: pointer.since,
        }),
        Err(e) => {
            warnings.push(format!(
                "suit: the persisted model {} no longer verifies ({e}); starting without it",
                pointer.model_id
            ));
            None
        }
    }
}

#[cfg(test)]
mod imu_resampler_tests {
    use super::*;

    fn message(values: &[(&str, f32)]) -> ImuMessage {
        ImuMessage {
            values: values.iter().map(|(k, v)| (k.to_string(), *v)).collect(),
        }
    }

    #[test]
    fn a_60_hz_stream_comes_out_at_30_hz_as_the_causal_import_computes_it() {
        let n = 600;
        let angle: Vec<f64> = (0..n)
            .map(|i| 30.0 * (i as f64 / 60.0 * std::f64::consts::TAU * 0.9).sin())
            .collect();
        let velocity: Vec<f64> = (0..n).map(|i| (i % 17) as f64 - 8.0).collect();
        let mut live = ImuResampler::new(60.0, 30.0).expect("rates");
        let mut out = Vec::new();
        for i in 0..n {
            let msg = message(&[
                ("left_thigh_angle", angle[i] as f32),
                ("left_thigh_velocity", velocity[i] as f32),
            ]);
            if let Some(m) = live.push(&msg) {
                out.push(m);
            }
        }
        // Input is f32 on the wire, as the live stream carries it.
        let wire = |x: &[f64]| x.iter().map(|v| f64::from(*v as f32)).collect::<Vec<_>>();
        let batch_angle =
            gaitcast_data::signal::resample_causal(&wire(&angle), 60.0, 30.0).expect("batch");
        let batch_velocity =
            gaitcast_data::signal::resample_causal(&wire(&velocity), 60.0, 30.0).expect("batch");
        assert_eq!(
            out.len(),
            batch_angle.len(),
            "one output per output instant"
        );
        assert_eq!(out.len(), n / 2);
        for (k, m) in out.iter().enumerate() {
            assert_eq!(
                m.values["left_thigh_angle"], batch_angle[k] as f32,
                "sample {k}"
            );
            assert_eq!(
                m.values["left_thigh_velocity"], batch_velocity[k] as f32,
                "sample {k}"
            );
        }
    }

    /// A real HuGaDB file's raw thigh channels, streamed at the source rate, give the causal
    /// import's angle and velocity columns sample for sample.
    #[test]
    fn raw_thigh_channels_give_the_causal_imports_columns() {
        use gaitcast_data::hugadb::{self, ImportOptions, LEFT_THIGH, RIGHT_THIGH};
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../../shared/datasets/hugadb-v1/HuGaDB_v1_various_01_05.txt");
        let raw = hugadb::parse_file(&path).expect("the real file (../shared beside the clone)");
        let opts = ImportOptions::default();
        assert_eq!(opts.alpha, ALPHA, "the live chain's filter is the import's");
        let seq = hugadb::convert(&raw, &opts)
            .expect("converts")
            .sequence
            .expect("kept");
        let mut live = ImuResampler::new(opts.rate_in, opts.rate_out).expect("rates");
        let mut out = Vec::new();
        for row in &raw.rows {
            let mut values = vec![];
            for (side, base) in [("left", LEFT_THIGH), ("right", RIGHT_THIGH)] {
                for (axis, c) in [("acc_x", 0), ("acc_z", 2), ("gyro_y", 4)] {
                    values.push((format!("{side}_thigh_{axis}"), row[base + c] as f32));
                }
            }
            let msg = ImuMessage {
                values: values.into_iter().collect(),
            };
            if let Some(m) = live.push(&msg) {
                out.push(m);
            }
        }
        assert_eq!(out.len(), seq.len());
        for (i, m) in out.iter().enumerate() {
            for (c, name) in seq.feature_names.iter().enumerate() {
                assert_eq!(m.values[name], seq.columns[c][i], "{name} sample {i}");
            }
            assert!(
                !m.values.contains_key("left_thigh_acc_x"),
                "raw channels are consumed"
            );
        }
    }

    #[test]
    fn an_upsampling_or_invalid_rate_is_refused_by_the_flag_name() {
        for bad in [10.0, 0.0, f64::NAN, -60.0] {
            let error = ImuResampler::new(bad, 30.0)
                .expect_err("refused")
                .to_string();
            assert!(error.contains("--imu-rate-hz"), "{bad}: {error}");
        }
    }
}
