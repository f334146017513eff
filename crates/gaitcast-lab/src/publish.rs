//! Publishing a model to one suit and recording what happened.
//!
//! Every bundle names its suit, expires, and carries the suit's next sequence number, issued by
//! the registry ([`Registry::next_sequence`], a counter under `registry/suits/<device>/`): a
//! suit refuses any bundle not above the highest it accepted, so a rollback publishes the
//! earlier model as a new, higher-numbered bundle, and a captured old bundle cannot be
//! replayed. A deployment is recorded `accepted` only on an ack signed by the suit's enrolled
//! key over the sha256 and sequence published; any other answer is recorded `unverified-ack`
//! with the reason, and never counts.

use std::path::{Path, PathBuf};
use std::time::Duration;

use gaitcast_bridge::bundle::{self, Bundle, BundleSource};
use gaitcast_bridge::keys::VerifyingKey;
use gaitcast_bridge::{DeviceName, Lab, LabKey, NetConfig, PublishOutcome, Security, SuitKeys};
use gaitcast_layout::{KeysLayout, RegistryLayout};
use gaitcast_registry::{ModelEntry, NewDeployment, Registry};

use gaitcast_bridge::trust::{Announced, RoleName, TrustMaterial};

use crate::error::{LabError, Result};
use crate::suits::enrolled_key;
use crate::trust::LabTrust;

/// One publication: what, to whom, signed with which key, over which network.
pub struct Publication<'a> {
    /// The registry root.
    pub root: &'a Path,
    pub device: &'a DeviceName,
    pub entry: &'a ModelEntry,
    /// δ in samples, carried in the bundle.
    pub delta: i64,
    /// The lab's secret key file (key mode: the lab has no root of trust).
    pub key: &'a Path,
    /// The lab's keys folder: in root mode the publish and timestamp roles' keys are read
    /// from its `publish/` and `timestamp/` folders.
    pub keys: &'a KeysLayout,
    pub net: &'a NetConfig,
    pub security: &'a Security,
    /// How long to wait for the ack.
    pub timeout: Duration,
    /// How long the bundle stays valid.
    pub valid_for_s: u64,
    /// Publish without an enrolled suit key (the answer is then never `accepted`).
    pub allow_unenrolled: bool,
    /// Put in front of the deployment's detail (`rollback from <model>; `).
    pub note: &'a str,
}

/// What a publication reports while it runs, in order.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// No key is enrolled for the suit and `allow_unenrolled` lets it go ahead.
    Unenrolled { device: String, path: PathBuf },
    /// The bundle is built.
    Built {
        model_id: String,
        experiment: String,
        model: String,
        delta: i64,
        device: String,
        sequence: u64,
        valid_for_s: u64,
        bytes: usize,
        sha256: String,
        key_id: String,
    },
    /// The bundle is on its way; the ack is awaited.
    Publishing {
        key_expr: String,
        listen: Vec<String>,
        connect: Vec<String>,
        tls: bool,
        timeout_s: f64,
    },
    /// The deployment is in the log but the catalog could not be opened to index it.
    NotIndexed { id: i64, log: PathBuf, why: String },
    /// What the lab session or the registry worked around, one sentence (the session's
    /// endpoint warnings, a torn line of the deployment log, …).
    Warning(String),
}

/// What a publication ended with.
#[derive(Debug, Clone, PartialEq)]
pub struct Published {
    /// The deployment's id in the log.
    pub deployment: i64,
    /// The outcome's name as recorded (`accepted`, `rejected`, `unverified-ack`, `timeout`, …).
    pub outcome: String,
    /// What the suit said, or why its answer does not count.
    pub said: String,
    /// True when the suit accepted (an authenticated ack).
    pub accepted: bool,
    /// The suit said, in its ack, that it has had no valid timestamp statement within its
    /// freshness window (root mode).
    pub stale: bool,
}

/// Builds, publishes, waits and records (see the [module docs](self)). Nothing is issued or
/// sent before the network settings, the TLS files and the suit's enrolled key check out.
pub fn publish(p: &Publication<'_>, events: &mut dyn FnMut(Event)) -> Result<Published> {
    let keys = SuitKeys::of(p.device);
    let trust = crate::trust::load(p.root)?;
    let signing = signing_keys(p, trust.as_ref())?;
    p.net.zenoh_config_secure(p.security, None)?;
    let suit_key = suit_key(p, trust.as_ref(), events)?;
    // A fresh number for every bundle built, published or not: numbers are never reused.
    let sequence = Registry::next_sequence(p.root, p.device)?;
    let material = match &trust {
        Some(t) => {
            let announced = Announced {
                sequence,
                model_id: p.entry.model_id.to_string(),
            };
            let issued =
                crate::trust::issue_timestamp(p.root, t, p.keys, Some((p.device, announced)))?;
            Some(crate::trust::material(t, Some(issued.doc), p.keys))
        }
        None => None,
    };
    let signers: Vec<&LabKey> = signing.iter().collect();
    let bundle = build(p, &signers, material, sequence)?;
    let key_id = signers.iter().map(|k| k.id()).collect::<Vec<_>>().join("+");
    events(Event::Built {
        model_id: p.entry.model_id.to_string(),
        experiment: p.entry.experiment.to_string(),
        model: p.entry.model.clone(),
        delta: p.delta,
        device: p.device.to_string(),
        sequence,
        valid_for_s: p.valid_for_s,
        bytes: bundle.bytes.len(),
        sha256: bundle.sha256.clone(),
        key_id,
    });
    let session = Lab::open_with(p.net, p.security)?;
    for warning in session.warnings() {
        events(Event::Warning(warning.to_string()));
    }
    events(Event::Publishing {
        key_expr: keys.model(),
        listen: p.net.listen.clone(),
        connect: p.net.connect.clone(),
        tls: p.security.tls.is_some(),
        timeout_s: p.timeout.as_secs_f64(),
    });
    let outcome = session.publish(&keys, &bundle, suit_key.as_ref(), p.timeout)?;
    drop(session);
    let detail = detail(p, sequence, &bundle, &outcome);
    let id = record(p, &outcome, &detail, events)?;
    if matches!(outcome, PublishOutcome::Accepted(_)) {
        keep_bundle(p.root, p.device, &bundle)?;
    }
    let said = match &outcome {
        PublishOutcome::Unverified { why, .. } => format!("not counted: {why}"),
        _ => outcome
            .ack()
            .map_or("no answer".to_string(), |a| a.reason.clone()),
    };
    Ok(Published {
        deployment: id,
        outcome: outcome.name().to_string(),
        said,
        accepted: matches!(outcome, PublishOutcome::Accepted(_)),
        stale: outcome.ack().is_some_and(|a| a.stale),
    })
}

/// The suit key enrolled for the device, or `None` when `allow_unenrolled` lets the
/// publication go ahead without one; otherwise an error that says how to enroll.
fn suit_key(
    p: &Publication<'_>,
    trust: Option<&LabTrust>,
    events: &mut dyn FnMut(Event),
) -> Result<Option<VerifyingKey>> {
    let device = p.device;
    // In root mode the root's list decides (as `enrolled_key` says), from the chain loaded once.
    let enrolled = match trust {
        Some(t) => t.suit_key(device),
        None => enrolled_key(p.root, device)?,
    };
    if let Some(key) = enrolled {
        return Ok(Some(key));
    }
    if let Some(trust) = trust {
        let v = trust.current.version();
        if p.allow_unenrolled {
            events(Event::Unenrolled {
                device: device.to_string(),
                path: RegistryLayout::new(p.root).trust_root(v),
            });
            return Ok(None);
        }
        return Err(LabError::Refused(format!(
            "root v{v} does not list {device} (withdrawn, or never enrolled): its acks would not \
             count; enroll it with `gaitcast keys enroll --suit {device} <suit.pub>`"
        )));
    }
    let path = RegistryLayout::new(p.root).suit_public_key(device);
    if p.allow_unenrolled {
        events(Event::Unenrolled {
            device: device.to_string(),
            path,
        });
        return Ok(None);
    }
    let suit_key = KeysLayout::relative()
        .suit_stem(device)
        .with_extension("key");
    Err(LabError::Refused(format!(
        "no suit key is enrolled for {device} ({}), so its ack could not be authenticated and \
         nothing would be recorded as accepted: on the suit, `gaitcast keys generate --suit \
         {device}` and run it with `--key {}`; at the lab, `gaitcast keys enroll --suit \
         {device} <suit.pub>` (or give --allow-unenrolled to publish anyway, recorded \
         unverified-ack)",
        path.display(),
        suit_key.display()
    )))
}

/// The keys that sign: in key mode the lab key, in root mode the publish role's keys found in
/// `keys/publish/` (at least its threshold).
fn signing_keys(p: &Publication<'_>, trust: Option<&LabTrust>) -> Result<Vec<LabKey>> {
    let Some(trust) = trust else {
        let key = LabKey::read(p.key).map_err(|e| {
            LabError::Refused(format!(
                "the lab key (create one with `gaitcast keys generate`): {e}"
            ))
        })?;
        return Ok(vec![key]);
    };
    let root = trust.root();
    if root.expires_at_unix <= bundle::unix_now() {
        return Err(LabError::Refused(format!(
            "root v{} expired at {} (Unix seconds): renew it with `gaitcast keys root renew` \
             (the root keys sign a new version)",
            root.version, root.expires_at_unix
        )));
    }
    let dir = p.keys.role_keys(RoleName::Publish.name());
    let available = crate::trust::role_keys(&dir)?;
    let found = crate::trust::signers(trust.root(), RoleName::Publish, &available, &dir)?;
    Ok(found.into_iter().cloned().collect())
}

fn build(
    p: &Publication<'_>,
    keys: &[&LabKey],
    trust: Option<TrustMaterial>,
    sequence: u64,
) -> Result<Bundle> {
    Ok(bundle::build_signed(
        &BundleSource {
            dir: &p.entry.dir,
            model_id: &p.entry.model_id,
            experiment: &p.entry.experiment,
            model: &p.entry.model,
            delta: p.delta,
            devices: &[p.device.to_string()],
            sequence,
            valid_for_s: p.valid_for_s,
        },
        keys,
        trust,
    )?)
}

/// The deployment's detail: the note, the sequence and sha256, and what the suit answered.
fn detail(p: &Publication<'_>, sequence: u64, bundle: &Bundle, outcome: &PublishOutcome) -> String {
    let note = p.note;
    match outcome {
        PublishOutcome::Unverified { ack, why } => format!(
            "{note}sequence={sequence}; sha256={}; not authenticated: {why}; the ack claimed \
             {} (accepted={}): {}",
            bundle.sha256, ack.code, ack.accepted, ack.reason
        ),
        _ => match outcome.ack() {
            Some(ack) => format!(
                "{note}sequence={sequence}; sha256={}; {}: {}",
                bundle.sha256, ack.code, ack.reason
            ),
            None => format!(
                "{note}sequence={sequence}; sha256={}; no ack within {} s",
                bundle.sha256,
                p.timeout.as_secs_f64()
            ),
        },
    }
}

/// Records the deployment: the log first, without the catalog, so what the suit now serves is
/// recorded even when a `query` holds the catalog; the next writable open indexes it.
fn record(
    p: &Publication<'_>,
    outcome: &PublishOutcome,
    detail: &str,
    events: &mut dyn FnMut(Event),
) -> Result<i64> {
    let (recorded, warnings) = gaitcast_registry::append_deployment(
        p.root,
        NewDeployment {
            suit: p.device,
            model_id: &p.entry.model_id,
            outcome: outcome.name(),
            detail: Some(detail),
        },
    )?;
    for warning in warnings {
        events(Event::Warning(warning.to_string()));
    }
    match Registry::open(p.root) {
        Ok(mut reg) => {
            for warning in reg.take_warnings() {
                events(Event::Warning(warning.to_string()));
            }
        }
        Err(e) => events(Event::NotIndexed {
            id: recorded.id,
            log: RegistryLayout::new(p.root).deployment_log(),
            why: e.to_string(),
        }),
    }
    Ok(recorded.id)
}

/// Keeps the bytes last published to a suit, for `gaitcast bridge serve`.
fn keep_bundle(root: &Path, device: &DeviceName, bundle: &Bundle) -> Result<()> {
    let layout = RegistryLayout::new(root);
    gaitcast_layout::fs::create_dir_all(&layout.suit(device))?;
    gaitcast_layout::fs::write_atomic(&layout.suit_current_bundle(device), &bundle.bytes)?;
    Ok(())
}
