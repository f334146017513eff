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
use crate::net::{Ack, ImuMessage, NetConfig, StepMessage, SuitKeys, SuitStatus};

/// How long a query for the current bundle waits for answers.
const QUERY_TIMEOUT: Duration = Duration::from_secs(2);
/// How often a node that serves nothing asks again.
const QUERY_EVERY: Duration = Duration::from_secs(1);

/// How a suit node is set up.
#[derive(Clone, Debug)]
pub struct NodeConfig {
    pub device: String,
    pub net: NetConfig,
    pub policy: Policy,
    /// Where accepted models are kept across restarts.
    pub state_dir: PathBuf,
    pub pipeline: PipelineConfig,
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
}

impl Shared {
    fn current(&self) -> Option<Arc<Installed>> {
        self.current.lock().map(|c| c.clone()).unwrap_or(None)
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
    /// bundles, answers status queries and asks the lab for the current bundle.
    pub fn start(config: NodeConfig) -> Result<Self> {
        let keys = SuitKeys::new(&config.device)?;
        fs::create_dir_all(&config.state_dir).map_err(BridgeError::io(
            &config.state_dir,
            "create the suit's state folder",
        ))?;
        let shared = Arc::new(Shared::default());
        if let Some(installed) = restore(&SuitLayout::new(&config.state_dir), &config.policy) {
            shared.install(installed);
        }
        let session = config.net.open()?;

        let (tx, rx) = mpsc::channel::<Vec<u8>>();
        let worker = {
            let (session, shared, keys) = (session.clone(), shared.clone(), keys.clone());
            let (policy, state) = (config.policy.clone(), SuitLayout::new(&config.state_dir));
            std::thread::Builder::new()
                .name(format!("suit-{}-bundles", keys.device()))
                .spawn(move || {
                    for bytes in rx {
                        let ack = handle_bundle(&bytes, &policy, &state, &shared, keys.device());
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
        let model_sub = session
            .declare_subscriber(keys.model())
            .callback(move |sample| {
                let _ = sub_tx.send(sample.payload().to_bytes().into_owned());
            })
            .wait()
            .map_err(BridgeError::zenoh(format!("subscribe to {}", keys.model())))?;
        let status = {
            let (shared, device, key) = (shared.clone(), keys.device().to_string(), keys.status());
            session
                .declare_queryable(keys.status())
                .callback(move |query| {
                    let status = status_of(&shared, &device);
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
                            if let Ok(sample) = reply.result() {
                                let _ = tx.send(sample.payload().to_bytes().into_owned());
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
                if let Some(s) = sample_from_imu(&msg, &features) {
                    return Some(s);
                }
            }
        }))
    }
}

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
    let claimed = bundle::peek(bytes).ok().map(|m| m.model_id);
    let mut ack = Ack {
        device: device.to_string(),
        bundle_sha256: sha256.clone(),
        model_id: claimed,
        accepted: true,
        code: "already-serving".into(),
        reason: String::new(),
        serving: None,
        at: gaitcast_layout::now_rfc3339(),
    };
    let current = shared.current();
    if current.as_ref().is_some_and(|c| c.sha256 == sha256) {
        ack.reason = "this bundle is the one served".into();
    } else {
        match install(bytes, policy, state, current.as_deref()) {
            Ok(Some(installed)) => {
                ack.code = "accepted".into();
                ack.reason = format!(
                    "verified (key {}, test input within {:.0e}) and installed",
                    installed.manifest.key_id,
                    bundle::TEST_TOLERANCE
                );
                shared.install(installed);
                shared.accepted.fetch_add(1, Ordering::Relaxed);
            }
            Ok(None) => ack.reason = "verified; the same model is already served".into(),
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

/// Verifies `bytes` and persists the model; `None` when it is the model already served.
fn install(
    bytes: &[u8],
    policy: &Policy,
    state: &SuitLayout,
    current: Option<&Installed>,
) -> Result<Option<Installed>, Rejection> {
    let sha = bundle::sha256_hex(bytes);
    let staging = state.staging(&sha[..16]);
    let _ = fs::remove_dir_all(&staging);
    let verified = match bundle::verify(bytes, policy, &staging) {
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
        return Ok(None);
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
    // The model was loaded from the staging folder; its weights are in memory, so the move
    // does not disturb it.
    Ok(Some(Installed {
        manifest: verified.manifest,
        model: verified.model,
        sha256: sha,
        since,
    }))
}

/// The model `current.json` points at, verified again; `None` (with a message on stderr)
/// when there is none, the pointer names a folder outside `models/`, or it no longer passes.
fn restore(state: &SuitLayout, policy: &Policy) -> Option<Installed> {
    let text = fs::read_to_string(state.current()).ok()?;
    let pointer: CurrentFile = serde_json::from_str(&text).ok()?;
    let Some(folder) = state.resolve_model_folder(&pointer.folder) else {
        eprintln!(
            "suit: {} points at {:?}, which is not a folder under {}/; starting without a model",
            state.current().display(),
            pointer.folder,
            SuitLayout::MODELS_DIR
        );
        return None;
    };
    let bytes = fs::read(folder.join(SuitLayout::BUNDLE_FILE)).ok()?;
    let staging = state.staging("restore");
    let _ = fs::remove_dir_all(&staging);
    let result = bundle::verify(&bytes, policy, &staging);
    let _ = fs::remove_dir_all(&staging);
    match result {
        Ok(v) => Some(Installed {
            manifest: v.manifest,
            model: v.model,
            sha256: v.sha256,
            since: pointer.since,
        }),
        Err(e) => {
            eprintln!(
                "suit: the persisted model {} no longer verifies ({e}); starting without it",
                pointer.model_id
            );
            None
        }
    }
}
