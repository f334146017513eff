//! The receive path: the subscriber that sizes each payload before it copies it, the bounded
//! queue, the worker that verifies and installs each bundle and answers it, and the late
//! joiner's query for its current bundle.

use std::fs;
use std::sync::atomic::Ordering;
use std::sync::{Arc, mpsc};

use gaitcast_layout::SuitLayout;
use zenoh::Wait;
use zenoh::pubsub::Subscriber;

use super::trust::Applied;
use super::{
    CurrentFile, Incoming, Installed, MAX_TRUST_BYTES, NodeConfig, QUERY_EVERY, QUERY_TIMEOUT,
    SequenceFile, Shared,
};
use crate::bundle::{self, Policy, Rejection};
use crate::error::{BridgeError, Result};
use crate::net::{Ack, SuitKeys};
use gaitcast_bundle::trust::TrustMaterial;

/// Starts the worker that answers every bundle of the queue, one at a time: verified and
/// installed ([`handle_bundle`]) or refused, the ack signed with the node's key when it has one.
pub(super) fn spawn_worker(
    rx: mpsc::Receiver<Incoming>,
    session: &zenoh::Session,
    shared: &Arc<Shared>,
    keys: &SuitKeys,
    config: &NodeConfig,
    layout: SuitLayout,
) -> Result<std::thread::JoinHandle<()>> {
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
                    Incoming::Trust(bytes) => handle_trust(&bytes, &layout, &shared, keys.device()),
                    Incoming::Oversized { size, sha256 } => {
                        oversized_ack(size, sha256, &policy, &shared, keys.device())
                    }
                };
                ack.root_version = shared.trust.root_version();
                ack.stale = shared.trust.stale();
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
        ))
}

/// Subscribes to the suit's `model` key: each payload's size is checked before any copy or
/// parse (over `max_bytes`: counted and queued as oversized), and the queue never waits (a
/// payload that finds it full is dropped and counted).
pub(super) fn subscribe(
    session: &zenoh::Session,
    keys: &SuitKeys,
    shared: &Arc<Shared>,
    tx: mpsc::SyncSender<Incoming>,
    max_bytes: usize,
) -> Result<Subscriber<()>> {
    let shared = shared.clone();
    session
        .declare_subscriber(keys.model())
        .callback(move |sample| {
            // The size first, before any copy or parse; then a queue that never waits.
            let payload = sample.payload();
            let incoming = if payload.len() > max_bytes {
                shared.oversized.fetch_add(1, Ordering::Relaxed);
                shared.rejected.fetch_add(1, Ordering::Relaxed);
                Incoming::Oversized {
                    size: payload.len(),
                    sha256: bundle::sha256_hex_of_parts(payload.slices()),
                }
            } else {
                Incoming::Bundle(payload.to_bytes().into_owned())
            };
            if let Err(mpsc::TrySendError::Full(_)) = tx.try_send(incoming) {
                shared.dropped.fetch_add(1, Ordering::Relaxed);
            }
        })
        .wait()
        .map_err(BridgeError::zenoh(format!("subscribe to {}", keys.model())))
}

/// Subscribes to the suit's `trust` key: messages up to [`MAX_TRUST_BYTES`] join the bundles'
/// queue (so a root and the bundle after it are handled in the order they came); larger ones
/// and those that find the queue full are dropped and counted.
pub(super) fn subscribe_trust(
    session: &zenoh::Session,
    keys: &SuitKeys,
    shared: &Arc<Shared>,
    tx: mpsc::SyncSender<Incoming>,
) -> Result<Subscriber<()>> {
    let shared = shared.clone();
    session
        .declare_subscriber(keys.trust())
        .callback(move |sample| {
            let payload = sample.payload();
            if payload.len() > MAX_TRUST_BYTES {
                shared.oversized.fetch_add(1, Ordering::Relaxed);
                return;
            }
            let incoming = Incoming::Trust(payload.to_bytes().into_owned());
            if let Err(mpsc::TrySendError::Full(_)) = tx.try_send(incoming) {
                shared.dropped.fetch_add(1, Ordering::Relaxed);
            }
        })
        .wait()
        .map_err(BridgeError::zenoh(format!("subscribe to {}", keys.trust())))
}

/// Applies a trust message (roots, a timestamp); the ack names its sha256, `trust-accepted`
/// or the refusal's code. A replayed timestamp is refused (`stale-statement`) here, unlike one
/// inside a bundle served again.
fn handle_trust(bytes: &[u8], layout: &SuitLayout, shared: &Shared, device: &str) -> Ack {
    let serving = shared.current().map(|c| c.manifest.model_id.clone());
    let mut ack = Ack::unread(device, bundle::sha256_hex(bytes), serving);
    if !shared.trust.in_root_mode() {
        ack.code = "no-root".into();
        ack.reason = "this suit trusts keys, not a root: it takes no trust messages".into();
        return ack;
    }
    let material = match serde_json::from_slice::<TrustMaterial>(bytes) {
        Ok(m) => m,
        Err(e) => {
            ack.code = "malformed-trust".into();
            ack.reason = format!("not a trust message: {e}");
            return ack;
        }
    };
    match shared.trust.apply(&material, device, layout, true) {
        Ok(applied) => {
            after_rotation(&applied, layout, shared);
            ack.accepted = true;
            ack.code = "trust-accepted".into();
            ack.reason = format!(
                "{} root(s) applied, timestamp {}; root v{}",
                applied.roots,
                if applied.timestamp {
                    "accepted"
                } else {
                    "none"
                },
                shared.trust.root_version().unwrap_or_default()
            );
        }
        Err(e) => {
            shared.rejected.fetch_add(1, Ordering::Relaxed);
            ack.code = e.code().into();
            ack.reason = e.to_string();
        }
    }
    ack
}

/// After a root that rotated the publish role: the bundle sequence floor is forgotten (TUF's
/// recovery from a fast-forward attack), in memory and on disk.
fn after_rotation(applied: &Applied, layout: &SuitLayout, shared: &Shared) {
    if applied.publish_rotated {
        shared.highest.store(0, Ordering::SeqCst);
        let _ = persist_sequence(layout, 0, "");
    }
}

/// A late joiner asks for its current bundle; the answer goes through the same worker. It asks
/// once, and again every second while it serves nothing (the lab may not be reachable yet); the
/// thread ends with the node.
pub(super) fn ask_for_current(
    session: &zenoh::Session,
    keys: &SuitKeys,
    shared: &Arc<Shared>,
    tx: mpsc::SyncSender<Incoming>,
    max_bytes: usize,
) {
    let (session, key) = (session.clone(), keys.model());
    let shared = Arc::downgrade(shared);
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
        root_version: None,
        stale: false,
    };
    let current = shared.current();
    if current.as_ref().is_some_and(|c| c.sha256 == sha256) {
        ack.reason = "this bundle is the one served".into();
    } else {
        let outcome = apply_header_trust(bytes, state, shared, device).and_then(|()| {
            let policy = shared.trust.policy(policy);
            let freshness = bundle::Freshness {
                newest: shared.trust.announced(),
                ..bundle::Freshness::now(device, shared.highest())
            };
            install(bytes, &policy, &freshness, state, current.as_deref())
        });
        match outcome {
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

/// Applies the trust material of a bundle's header (root mode), before the bundle is checked
/// against the root it leaves. A bundle served again carries the timestamp of its day: not a
/// refusal. A refused root refuses the bundle.
fn apply_header_trust(
    bytes: &[u8],
    state: &SuitLayout,
    shared: &Shared,
    device: &str,
) -> Result<(), Rejection> {
    if !shared.trust.in_root_mode() {
        return Ok(());
    }
    let Some(material) = bundle::trust_material(bytes)? else {
        return Ok(());
    };
    let applied = shared.trust.apply(&material, device, state, false)?;
    after_rotation(&applied, state, shared);
    Ok(())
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
    let serving = shared.current().map(|c| c.manifest.model_id.clone());
    Ack {
        code: rejection.code().into(),
        reason: rejection.to_string(),
        ..Ack::unread(device, sha256, serving)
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
