//! The lab's side of the root of trust: the chain of roots it signed, the keys of each role,
//! and the timestamp statements it issues.
//!
//! On disk: every root under `registry/trust/roots/<version>.json` (never removed: a suit walks
//! the chain from the version it has), the newest statement in `registry/trust/timestamp.json`,
//! and each role's secret keys as `<key id>.key` files in a folder of their own
//! (`keys/root/`, `keys/publish/`, `keys/timestamp/` by default; the root keys belong offline
//! and are read from `--root-keys`). A lab with no `roots/` is in *key mode*: one lab key signs
//! bundles, as before the root existed.
//!
//! Every change of the root ([`update_root`]) is a new version signed by every root key at
//! hand that the old or the new root names, checked by the suit's own rule before it is
//! written ([`TrustedRoot::update`]): a change that a suit would refuse is never stored.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use gaitcast_bridge::keys::{LabKey, VerifyingKey};
use gaitcast_bridge::trust::{
    Announced, RoleKeys, RoleName, Root, SignedDoc, Timestamp, TrustMaterial, TrustedRoot, sign_doc,
};
use gaitcast_layout::{KeysLayout, RegistryLayout};

use crate::error::{LabError, Result};

/// The lab's chain of roots, checked from version 1 by the suits' rule.
#[derive(Debug, Clone)]
pub struct LabTrust {
    /// Every root, oldest first.
    pub chain: Vec<SignedDoc>,
    /// The newest, trusted.
    pub current: TrustedRoot,
}

impl LabTrust {
    pub fn root(&self) -> &Root {
        &self.current.root
    }

    /// The ack key of `device`, when the root lists it.
    pub fn suit_key(&self, device: &str) -> Option<VerifyingKey> {
        self.current.root.suit_key(device)
    }
}

fn io(path: &Path, what: &'static str) -> impl FnOnce(std::io::Error) -> LabError {
    let path = path.to_path_buf();
    move |source| LabError::Io { path, what, source }
}

/// The lab's chain (`None`: key mode, no root yet), each root checked against the one before.
pub fn load(registry: &Path) -> Result<Option<LabTrust>> {
    let layout = RegistryLayout::new(registry);
    if !layout.trust_roots().exists() {
        return Ok(None);
    }
    let mut chain = Vec::new();
    let mut current: Option<TrustedRoot> = None;
    for version in 1.. {
        let path = layout.trust_root(version);
        let bytes = match std::fs::read(&path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => break,
            Err(e) => return Err(io(&path, "read the root")(e)),
        };
        let bad = |message: String| LabError::Refused(format!("{}: {message}", path.display()));
        let doc = SignedDoc::from_json(&bytes).map_err(bad)?;
        let next = match &current {
            None => TrustedRoot::first(doc.clone()),
            Some(c) => c.update(doc.clone(), None, None),
        }
        .map_err(|e| bad(e.to_string()))?;
        chain.push(doc);
        current = Some(next);
    }
    let current = current.ok_or_else(|| {
        LabError::Refused(format!(
            "{}: the folder holds no 1.json (gaitcast keys root init)",
            layout.trust_roots().display()
        ))
    })?;
    Ok(Some(LabTrust { chain, current }))
}

/// The lab's chain, or an error that says how to make one.
pub fn require(registry: &Path) -> Result<LabTrust> {
    load(registry)?.ok_or_else(|| {
        LabError::Refused(format!(
            "{} has no root of trust yet: create one with `gaitcast keys root init`",
            RegistryLayout::new(registry).trust_roots().display()
        ))
    })
}

/// The secret keys in a role's folder (`<id>.key`), by id; a missing folder holds none.
pub fn role_keys(dir: &Path) -> Result<BTreeMap<String, LabKey>> {
    let mut out = BTreeMap::new();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Ok(out);
    };
    let mut paths: Vec<PathBuf> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "key"))
        .collect();
    paths.sort();
    for path in paths {
        let key = LabKey::read(&path)?;
        out.insert(key.id(), key);
    }
    Ok(out)
}

/// The keys of `role` in `root` found among `available`; an error naming the shortfall when
/// they are fewer than the role's threshold.
pub fn signers<'a>(
    root: &Root,
    role: RoleName,
    available: &'a BTreeMap<String, LabKey>,
    dir: &Path,
) -> Result<Vec<&'a LabKey>> {
    let r = root.roles.get(role);
    let found: Vec<&LabKey> = r
        .key_ids
        .iter()
        .filter_map(|id| available.get(id))
        .collect();
    if found.len() < r.threshold as usize {
        return Err(LabError::Refused(format!(
            "the {role} role of root v{} needs {} of its keys {:?}; {} holds {}",
            root.version,
            r.threshold,
            r.key_ids,
            dir.display(),
            found.len()
        )));
    }
    Ok(found)
}

/// Writes `key` as `<dir>/<id>.key` and `.pub`.
fn write_key(dir: &Path, key: &LabKey) -> Result<PathBuf> {
    let stem = dir.join(key.id());
    key.write(&stem)?;
    Ok(stem.with_extension("key"))
}

/// Generates `n` keys into `dir`.
fn generate(dir: &Path, n: usize) -> Result<Vec<LabKey>> {
    (0..n)
        .map(|_| {
            let key = LabKey::generate();
            write_key(dir, &key)?;
            Ok(key)
        })
        .collect()
}

/// What [`init`] made.
#[derive(Debug, Clone)]
pub struct Initialized {
    pub root: PathBuf,
    pub root_keys: Vec<String>,
    pub threshold: u32,
    pub publish_key: String,
    pub timestamp_key: String,
    /// Suits whose enrolled key (`registry/suits/<device>/suit.pub`) the root lists.
    pub suits: Vec<String>,
}

/// Creates root v1: `n_root` root keys (of which `threshold` sign) in `keys.role_keys("root")`
/// (or `root_keys_dir`), one publish and one timestamp key, and every suit already enrolled by
/// key. Refused when the lab has a root.
pub fn init(
    registry: &Path,
    keys: &KeysLayout,
    root_keys_dir: Option<&Path>,
    n_root: usize,
    threshold: u32,
    valid_for_s: u64,
) -> Result<Initialized> {
    let layout = RegistryLayout::new(registry);
    if layout.trust_roots().exists() {
        return Err(LabError::Refused(format!(
            "{} exists: the lab has a root already (gaitcast keys root show)",
            layout.trust_roots().display()
        )));
    }
    if n_root == 0 || threshold == 0 || threshold as usize > n_root {
        return Err(LabError::Refused(format!(
            "a threshold of {threshold} of {n_root} root keys: give 1 ≤ threshold ≤ keys"
        )));
    }
    let root_dir = root_keys_dir.map_or_else(|| keys.role_keys("root"), Path::to_path_buf);
    let root_keys = generate(&root_dir, n_root)?;
    let publish = generate(&keys.role_keys("publish"), 1)?;
    let timestamp = generate(&keys.role_keys("timestamp"), 1)?;
    let role = |k: &[LabKey], threshold| RoleKeys {
        keys: k.iter().map(LabKey::public).collect(),
        threshold,
    };
    let mut root = Root::first_version(
        &role(&root_keys, threshold),
        &role(&publish, 1),
        &role(&timestamp, 1),
        gaitcast_bridge::bundle::unix_now().saturating_add(valid_for_s),
    );
    let mut suits = Vec::new();
    for device in crate::suits::enrolled_suits(registry) {
        if let Some(key) = crate::suits::enrolled_key_of(registry, &device) {
            root.enroll_suit(&device, &key);
            suits.push(device);
        }
    }
    let signing: Vec<&LabKey> = root_keys.iter().collect();
    let doc = sign_doc(&root, &signing);
    TrustedRoot::first(doc.clone()).map_err(|e| LabError::Refused(e.to_string()))?;
    gaitcast_layout::fs::create_dir_all(&layout.trust_roots())?;
    let path = layout.trust_root(1);
    gaitcast_layout::fs::write_atomic(&path, &doc.to_json())?;
    Ok(Initialized {
        root: path,
        root_keys: root_keys.iter().map(LabKey::id).collect(),
        threshold,
        publish_key: publish[0].id(),
        timestamp_key: timestamp[0].id(),
        suits,
    })
}

/// Writes the next root: the current one with `edit` applied, signed by every key in
/// `root_keys_dir` that the old or the new root role names, and checked by the suits' rule
/// (a threshold of the old root keys and of the new) before it is written. `edit` says what
/// it changed (for the caller to print), or refuses.
pub fn update_root(
    registry: &Path,
    root_keys_dir: &Path,
    valid_for_s: u64,
    edit: impl FnOnce(&mut Root) -> Result<String>,
) -> Result<(TrustedRoot, String)> {
    let trust = require(registry)?;
    let mut next = trust
        .root()
        .next_version(gaitcast_bridge::bundle::unix_now().saturating_add(valid_for_s));
    let said = edit(&mut next)?;
    let available = role_keys(root_keys_dir)?;
    let mut signing: Vec<&LabKey> = Vec::new();
    for id in trust
        .root()
        .roles
        .root
        .key_ids
        .iter()
        .chain(&next.roles.root.key_ids)
    {
        if let Some(key) = available.get(id)
            && !signing.iter().any(|k| k.id() == *id)
        {
            signing.push(key);
        }
    }
    let doc = sign_doc(&next, &signing);
    let trusted = trust.current.update(doc.clone(), None, None).map_err(|e| {
        LabError::Refused(format!(
            "root v{} would be refused by the suits: {e} (root keys read from {})",
            next.version,
            root_keys_dir.display()
        ))
    })?;
    let path = RegistryLayout::new(registry).trust_root(next.version);
    gaitcast_layout::fs::write_atomic(&path, &doc.to_json())?;
    Ok((trusted, said))
}

/// A new key for `role` (generated into its folder; for the root role, `n` keys of which
/// `threshold` sign, into `root_keys_dir`): the role's keys are replaced by the new ones.
pub fn rotate(
    registry: &Path,
    keys: &KeysLayout,
    root_keys_dir: &Path,
    role: RoleName,
    n: usize,
    threshold: u32,
    valid_for_s: u64,
) -> Result<(TrustedRoot, String)> {
    if n == 0 || threshold == 0 || threshold as usize > n {
        return Err(LabError::Refused(format!(
            "a threshold of {threshold} of {n} keys: give 1 ≤ threshold ≤ keys"
        )));
    }
    let dir = match role {
        RoleName::Root => root_keys_dir.to_path_buf(),
        other => keys.role_keys(other.name()),
    };
    let fresh = generate(&dir, n)?;
    let publics: Vec<VerifyingKey> = fresh.iter().map(LabKey::public).collect();
    update_root(registry, root_keys_dir, valid_for_s, |root| {
        let old = root.roles.get(role).key_ids.clone();
        root.set_role(role, &publics, threshold);
        Ok(format!(
            "the {role} role is now {:?} ({threshold} of {n}; was {old:?}), new key(s) in {}",
            root.roles.get(role).key_ids,
            dir.display()
        ))
    })
}

/// Removes the key `id` from every role; refused when a role would fall below its threshold
/// (rotate that role instead).
pub fn revoke(
    registry: &Path,
    root_keys_dir: &Path,
    id: &str,
    valid_for_s: u64,
) -> Result<(TrustedRoot, String)> {
    update_root(registry, root_keys_dir, valid_for_s, |root| {
        let from = root.remove_key(id);
        if from.is_empty() {
            return Err(LabError::Refused(format!(
                "no role of root v{} names key {id}",
                root.version - 1
            )));
        }
        for name in &from {
            let r = root.roles.get(*name);
            if r.key_ids.len() < r.threshold as usize {
                return Err(LabError::Refused(format!(
                    "without key {id} the {name} role keeps {} key(s), below its threshold {}: \
                     rotate it instead (gaitcast keys rotate --role {name})",
                    r.key_ids.len(),
                    r.threshold
                )));
            }
        }
        Ok(format!(
            "key {id} revoked from the {} role(s)",
            from.iter().map(|r| r.name()).collect::<Vec<_>>().join(", ")
        ))
    })
}

/// A timestamp statement the lab issued: signed, and as it reads.
#[derive(Debug, Clone)]
pub struct Issued {
    pub doc: SignedDoc,
    pub statement: Timestamp,
}

/// Issues the next timestamp statement under `trust` (the lab's chain, loaded by the caller):
/// the last one's announcements with `announce` added, signed by the timestamp keys in `keys`,
/// numbered one above the last under a lock; written to `registry/trust/timestamp.json` and
/// returned.
pub fn issue_timestamp(
    registry: &Path,
    trust: &LabTrust,
    keys: &KeysLayout,
    announce: Option<(&str, Announced)>,
) -> Result<Issued> {
    let layout = RegistryLayout::new(registry);
    let lock = gaitcast_layout::fs::lock_exclusive(&layout.trust_lock())?;
    let last = std::fs::read(layout.trust_timestamp())
        .ok()
        .and_then(|b| SignedDoc::from_json(&b).ok())
        .and_then(|d| serde_json::from_str::<Timestamp>(&d.signed).ok());
    let mut devices = last.as_ref().map(|t| t.devices.clone()).unwrap_or_default();
    // Withdrawn suits are announced no more.
    devices.retain(|d, _| trust.root().suits.contains_key(d));
    if let Some((device, announced)) = announce {
        devices.insert(device.to_string(), announced);
    }
    let counter = last.map_or(1, |t| t.counter + 1);
    let statement = Timestamp::new(
        trust.current.version(),
        counter,
        devices,
        gaitcast_layout::now_rfc3339(),
    );
    let dir = keys.role_keys(RoleName::Timestamp.name());
    let available = role_keys(&dir)?;
    let signing = signers(trust.root(), RoleName::Timestamp, &available, &dir)?;
    let doc = sign_doc(&statement, &signing);
    trust
        .current
        .check_timestamp(&doc, None)
        .map_err(|e| LabError::Refused(format!("the timestamp would be refused: {e}")))?;
    gaitcast_layout::fs::write_atomic(&layout.trust_timestamp(), &doc.to_json())?;
    drop(lock);
    Ok(Issued { doc, statement })
}

/// One suit's answer to a renewed statement.
#[derive(Debug, Clone, PartialEq)]
pub struct Renewed {
    pub device: String,
    /// `accepted`, `rejected`, `unverified-ack` or `timeout`.
    pub outcome: String,
    /// The suit's code and reason, or why its answer does not count.
    pub said: String,
}

/// Issues the next timestamp statement and pushes it, with the root chain, to every suit the
/// root lists over `lab`, waiting up to `timeout` for each answer (signed by the suit's listed
/// key to count). The statement's counter and each suit's answer.
pub fn renew(
    registry: &Path,
    keys: &KeysLayout,
    lab: &gaitcast_bridge::Lab,
    timeout: std::time::Duration,
) -> Result<(u64, Vec<Renewed>)> {
    let trust = require(registry)?;
    let issued = issue_timestamp(registry, &trust, keys, None)?;
    let counter = issued.statement.counter;
    let material = material(&trust, Some(issued.doc), keys);
    let mut answers = Vec::new();
    for device in trust.root().suits.keys() {
        let keys = gaitcast_bridge::SuitKeys::new(device)?;
        let outcome = lab.push_trust(&keys, &material, trust.suit_key(device).as_ref(), timeout)?;
        let said = match &outcome {
            gaitcast_bridge::PublishOutcome::Unverified { why, .. } => {
                format!("not counted: {why}")
            }
            other => other.ack().map_or("no answer".to_string(), |a| {
                format!("{}: {}", a.code, a.reason)
            }),
        };
        answers.push(Renewed {
            device: device.clone(),
            outcome: outcome.name().to_string(),
            said,
        });
    }
    Ok((counter, answers))
}

/// What a suit needs to check a bundle or stay fresh: the whole chain, `timestamp`, and the
/// CA's revocation list when `keys`' TLS folder holds one.
pub fn material(
    trust: &LabTrust,
    timestamp: Option<SignedDoc>,
    keys: &KeysLayout,
) -> TrustMaterial {
    TrustMaterial {
        roots: trust.chain.clone(),
        timestamp,
        crl: std::fs::read_to_string(keys.tls().crl()).ok(),
    }
}
