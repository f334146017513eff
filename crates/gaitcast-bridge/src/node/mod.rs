//! The suit runtime's network side: a [`SuitNode`] receives bundles, verifies them, installs
//! them atomically and answers; it runs the streaming pipeline on samples and publishes steps.
//!
//! Bundles arrive on the suit's `model` key (a put, or the answer to the query the node sends
//! when it starts, which is how a suit that joins late gets its current model). A worker
//! thread verifies each one ([`bundle::verify`](crate::bundle::verify)) and, only when every
//! check passes, commits the unpacked model folder to `<state>/models/<sha16>/` (fsynced,
//! renamed), points `<state>/current.json` at it (an atomic, fsynced write) and swaps the
//! in-memory model pointer. Every path of the state folder comes from [`SuitLayout`], and a
//! `current.json` that names anything but a folder under `models/` is not followed. The
//! inference loop picks the new model up between two samples
//! ([`Pipeline::swap_model`](gaitcast_suit::pipeline::Pipeline::swap_model), history kept). On
//! any failure the node answers with the rejection and keeps serving what it served. A
//! restarted node reloads `current.json` and verifies its bundle again against its present
//! trust store.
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
//!
//! The rooms: `bundles` the receive path (subscriber, queue, worker, verification and
//! installation, the late joiner's query), `restore` what a restarted node takes back from its
//! state folder, `run` the inference loop, `imu` the live IMU input, `status` the signed status
//! answers.

mod bundles;
mod imu;
mod restore;
mod run;
mod status;
mod trust;

use std::fs;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, mpsc};
use std::time::{Duration, Instant};

use gaitcast_layout::SuitLayout;
use gaitcast_suit::pipeline::PipelineConfig;
use serde::{Deserialize, Serialize};
use zenoh::pubsub::Subscriber;
use zenoh::query::Queryable;

use crate::bundle::{Manifest, Policy};
use crate::error::{BridgeError, Result};
use crate::keys::SuitKey;
use crate::net::{NetConfig, Security, SuitKeys, SuitStatus};
use gaitcast_bundle::trust::SignedDoc;

pub use imu::{ImuResampler, sample_from_imu};
pub use run::{Pace, RunSummary};

/// How long a query for the current bundle waits for answers.
const QUERY_TIMEOUT: Duration = Duration::from_secs(2);
/// How often a node that serves nothing asks again.
const QUERY_EVERY: Duration = Duration::from_secs(1);
/// Bundles waiting for the worker, at most (each at most the policy's `max_bytes`).
pub const QUEUE_BUNDLES: usize = 2;
/// What zenoh may receive beyond the bundle limit in one message (so that a bundle just over
/// the limit still reaches the node's own check and is answered `oversized`).
pub const FRAME_SLACK: usize = 64 << 10;

/// The largest trust message (roots and a timestamp) a suit reads.
pub const MAX_TRUST_BYTES: usize = 1 << 20;

/// What the subscribers hand the worker.
enum Incoming {
    Bundle(Vec<u8>),
    /// A trust message (JSON trust material) from the suit's `trust` key.
    Trust(Vec<u8>),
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
    /// The root the suit was enrolled with (root mode: bundles need the root's publish role,
    /// and `policy.trust` is not used); `None`: the keys of `policy.trust` sign bundles.
    pub root: Option<SignedDoc>,
    /// Root mode: how long the suit may go without a valid timestamp statement before it
    /// reports itself stale (`None`: never).
    pub freshness_window: Option<Duration>,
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
    /// The root, timestamp floor and freshness clock (root mode).
    trust: trust::Trust,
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

/// The session's security: in root mode with TLS, every handshake checks the revocation list
/// in the state folder (which the lab renews through the trust material), started from the
/// CA's `crl.pem` beside its certificate, or from an empty list.
fn crl_security(config: &NodeConfig, layout: &SuitLayout) -> Result<Security> {
    let (Some(identity), Some(_)) = (&config.security.tls, &config.root) else {
        return Ok(config.security.clone());
    };
    let path = layout.crl();
    if !path.exists() {
        let first = identity
            .crl()
            .and_then(|p| fs::read(p).ok())
            .unwrap_or_default();
        gaitcast_layout::fs::write_atomic(&path, &first)
            .map_err(|e| BridgeError::Config(format!("{}: {e}", path.display())))?;
    }
    Ok(Security {
        crl: Some(path),
        ..config.security.clone()
    })
}

/// A running suit node.
pub struct SuitNode {
    keys: SuitKeys,
    session: zenoh::Session,
    shared: Arc<Shared>,
    pipeline: PipelineConfig,
    contract_features: Vec<String>,
    _model_sub: Subscriber<()>,
    _trust_sub: Subscriber<()>,
    _status: Queryable<()>,
    _worker: std::thread::JoinHandle<()>,
    /// What the start had to say ([`SuitNode::warnings`]).
    warnings: Vec<String>,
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
        let layout = SuitLayout::new(&config.state_dir);
        let mut warnings = Vec::new();
        // The revocation list's file first: the trust state reads when the list it holds was made.
        let security = crl_security(&config, &layout)?;
        let ca = config.security.tls.as_ref().map(|t| t.ca.clone());
        let trust = trust::Trust::start(
            config.root.as_ref(),
            config.freshness_window,
            &layout,
            keys.device(),
            ca.as_deref(),
            &mut warnings,
        )
        .map_err(|e| BridgeError::Config(format!("the suit's root: {e}")))?;
        let shared = Arc::new(Shared {
            trust,
            ..Shared::default()
        });
        let policy = shared.trust.policy(&config.policy);
        restore::restore_state(&layout, &policy, keys.device(), &shared, &mut warnings);
        let max_bytes = config.policy.max_bytes;
        let session = config
            .net
            .open_secure(&security, Some(max_bytes.saturating_add(FRAME_SLACK)))?;
        warnings.extend(config.net.warnings(&security));

        let (tx, rx) = mpsc::sync_channel::<Incoming>(QUEUE_BUNDLES);
        let worker = bundles::spawn_worker(rx, &session, &shared, &keys, &config, layout)?;
        let model_sub = bundles::subscribe(&session, &keys, &shared, tx.clone(), max_bytes)?;
        let trust_sub = bundles::subscribe_trust(&session, &keys, &shared, tx.clone())?;
        let status = status::declare(&session, &keys, &shared, config.identity.clone())?;
        bundles::ask_for_current(&session, &keys, &shared, tx, max_bytes);
        Ok(Self {
            keys,
            session,
            shared,
            pipeline: config.pipeline,
            contract_features: config.policy.contract.features.clone(),
            _model_sub: model_sub,
            _trust_sub: trust_sub,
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
        status::status_of(&self.shared, self.keys.device())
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
}
