//! Checking the documents: thresholds of distinct keys, the root chain, timestamps.

use std::collections::BTreeSet;

use sha2::{Digest, Sha256};

use super::docs::{
    ROOT_TYPE, Role, RoleName, Root, SPEC_VERSION, SignedDoc, TIMESTAMP_TYPE, Timestamp,
};
use crate::keys::{TrustStore, key_id};

/// Why a root or a timestamp was refused. [`TrustRejection::code`] is stable (acks carry it).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum TrustRejection {
    #[error("malformed {what}: {message}")]
    Malformed { what: &'static str, message: String },
    #[error(
        "{what} is signed by {valid} valid key(s) of the {role} role; its threshold is {threshold}"
    )]
    BelowThreshold {
        what: &'static str,
        role: RoleName,
        valid: usize,
        threshold: u32,
    },
    #[error(
        "root v{version} is not signed by a threshold of the trusted root v{trusted}'s root keys \
         ({valid} of {threshold}): a rotation must be signed by the old keys and the new"
    )]
    NotChained {
        version: u64,
        trusted: u64,
        valid: usize,
        threshold: u32,
    },
    #[error(
        "root v{version} does not follow the trusted root v{trusted} (roots go one version at a time)"
    )]
    RootVersion { version: u64, trusted: u64 },
    #[error("root v{version} expired at {expires_at_unix} (Unix seconds); it is {now_unix}")]
    RootExpired {
        version: u64,
        expires_at_unix: u64,
        now_unix: u64,
    },
    #[error("root v{version} no longer lists {device}: the lab has withdrawn this suit")]
    RootOmitsDevice { version: u64, device: String },
    #[error(
        "timestamp counter {counter} is not above {last}, the last this suit accepted (a replayed \
         statement)"
    )]
    StaleStatement { counter: u64, last: u64 },
}

impl TrustRejection {
    pub fn code(&self) -> &'static str {
        match self {
            Self::Malformed { .. } => "malformed-trust",
            Self::BelowThreshold { .. } => "below-threshold",
            Self::NotChained { .. } => "root-not-chained",
            Self::RootVersion { .. } => "root-version",
            Self::RootExpired { .. } => "root-expired",
            Self::RootOmitsDevice { .. } => "root-omits-device",
            Self::StaleStatement { .. } => "stale-statement",
        }
    }
}

/// A root this side trusts, with its signed form.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TrustedRoot {
    pub doc: SignedDoc,
    pub root: Root,
}

/// An id for a role's keys and threshold: it changes exactly when the role is rotated.
pub fn role_fingerprint(role: &Role) -> String {
    let ids: BTreeSet<&str> = role.key_ids.iter().map(String::as_str).collect();
    let text = format!(
        "{}|{}",
        ids.into_iter().collect::<Vec<_>>().join(","),
        role.threshold
    );
    hex::encode(&Sha256::digest(text.as_bytes())[..8])
}

impl TrustedRoot {
    /// The first root, as installed on a suit or made by the lab: well formed and signed by a
    /// threshold of its own root role.
    pub fn first(doc: SignedDoc) -> Result<Self, TrustRejection> {
        let root = parse_root(&doc)?;
        count_role(&doc, &root, RoleName::Root, "the root")?;
        Ok(Self { doc, root })
    }

    pub fn version(&self) -> u64 {
        self.root.version
    }

    /// The next root, checked by TUF's rule: version one above, a threshold of this root's root
    /// keys and a threshold of its own, not expired when `now_unix` is known, and (when
    /// `device` is given) still listing the device.
    pub fn update(
        &self,
        doc: SignedDoc,
        now_unix: Option<u64>,
        device: Option<&str>,
    ) -> Result<Self, TrustRejection> {
        let root = parse_root(&doc)?;
        if root.version != self.root.version + 1 {
            return Err(TrustRejection::RootVersion {
                version: root.version,
                trusted: self.root.version,
            });
        }
        let old = &self.root.roles.root;
        let valid = valid_signers(&doc, &self.root, old);
        if valid < old.threshold as usize {
            return Err(TrustRejection::NotChained {
                version: root.version,
                trusted: self.root.version,
                valid,
                threshold: old.threshold,
            });
        }
        count_role(&doc, &root, RoleName::Root, "the new root")?;
        if let Some(now) = now_unix
            && now >= root.expires_at_unix
        {
            return Err(TrustRejection::RootExpired {
                version: root.version,
                expires_at_unix: root.expires_at_unix,
                now_unix: now,
            });
        }
        if let Some(device) = device
            && !root.suits.contains_key(device)
        {
            return Err(TrustRejection::RootOmitsDevice {
                version: root.version,
                device: device.to_string(),
            });
        }
        Ok(Self { doc, root })
    }

    /// Applies the roots of `chain` above this version, in order; the last trusted root and
    /// how many were applied. The first refusal stops the walk (nothing after it is applied,
    /// and what was applied before it is returned with it).
    pub fn apply_chain(
        &self,
        chain: &[SignedDoc],
        now_unix: Option<u64>,
        device: Option<&str>,
    ) -> (Self, usize, Option<TrustRejection>) {
        let mut current = self.clone();
        let mut applied = 0;
        for doc in chain {
            // Roots this side already has (or older) are skipped unread, by version alone.
            match parse_root(doc) {
                Ok(r) if r.version <= current.root.version => continue,
                Err(e) => return (current, applied, Some(e)),
                Ok(_) => {}
            }
            match current.update(doc.clone(), now_unix, device) {
                Ok(next) => {
                    current = next;
                    applied += 1;
                }
                Err(e) => return (current, applied, Some(e)),
            }
        }
        (current, applied, None)
    }

    /// The publish role as a trust store: its keys and its threshold.
    pub fn publish_store(&self) -> TrustStore {
        let role = &self.root.roles.publish;
        let keys = role
            .key_ids
            .iter()
            .filter_map(|id| self.root.key(id))
            .collect();
        TrustStore::with_threshold(keys, role.threshold as usize)
    }

    /// The timestamp statement in `doc`, when a threshold of this root's timestamp role signed
    /// it and its counter is above `last` (`None`: no statement accepted yet).
    pub fn check_timestamp(
        &self,
        doc: &SignedDoc,
        last: Option<u64>,
    ) -> Result<Timestamp, TrustRejection> {
        let statement: Timestamp =
            serde_json::from_str(&doc.signed).map_err(|e| TrustRejection::Malformed {
                what: "timestamp",
                message: e.to_string(),
            })?;
        if statement.kind != TIMESTAMP_TYPE || statement.spec_version != SPEC_VERSION {
            return Err(TrustRejection::Malformed {
                what: "timestamp",
                message: format!(
                    "type {:?} v{} is not {TIMESTAMP_TYPE} v{SPEC_VERSION}",
                    statement.kind, statement.spec_version
                ),
            });
        }
        count_role(doc, &self.root, RoleName::Timestamp, "the timestamp")?;
        if let Some(last) = last
            && statement.counter <= last
        {
            return Err(TrustRejection::StaleStatement {
                counter: statement.counter,
                last,
            });
        }
        Ok(statement)
    }
}

/// Parses and checks a root's form: type, version of the format, every role's keys listed
/// under their own ids, thresholds from 1 to the role's size, valid suit names and keys.
fn parse_root(doc: &SignedDoc) -> Result<Root, TrustRejection> {
    let bad = |message: String| TrustRejection::Malformed {
        what: "root",
        message,
    };
    let root: Root = serde_json::from_str(&doc.signed).map_err(|e| bad(e.to_string()))?;
    if root.kind != ROOT_TYPE || root.spec_version != SPEC_VERSION {
        return Err(bad(format!(
            "type {:?} v{} is not {ROOT_TYPE} v{SPEC_VERSION}",
            root.kind, root.spec_version
        )));
    }
    if root.version == 0 {
        return Err(bad("versions start at 1".into()));
    }
    for (id, public) in &root.keys {
        let key = super::docs::parse_public(public)
            .ok_or_else(|| bad(format!("key {id} is not an ed25519 public key")))?;
        if key_id(&key) != *id {
            return Err(bad(format!("key {id} is listed under another key's id")));
        }
    }
    for name in RoleName::ALL {
        let role = root.roles.get(name);
        let distinct: BTreeSet<&String> = role.key_ids.iter().collect();
        if distinct.len() != role.key_ids.len() {
            return Err(bad(format!("the {name} role names a key twice")));
        }
        if let Some(missing) = role.key_ids.iter().find(|id| !root.keys.contains_key(*id)) {
            return Err(bad(format!(
                "the {name} role names key {missing}, which is not listed"
            )));
        }
        if role.threshold == 0 || role.threshold as usize > role.key_ids.len() {
            return Err(bad(format!(
                "the {name} role's threshold {} is not between 1 and its {} key(s)",
                role.threshold,
                role.key_ids.len()
            )));
        }
    }
    for (device, public) in &root.suits {
        if !gaitcast_layout::is_device_name(device) {
            return Err(bad(format!("suit {device:?} is not a device name")));
        }
        if super::docs::parse_public(public).is_none() {
            return Err(bad(format!(
                "suit {device}'s key is not an ed25519 public key"
            )));
        }
    }
    Ok(root)
}

/// How many distinct keys of `role` (as listed in `root`) signed `doc` validly.
fn valid_signers(doc: &SignedDoc, root: &Root, role: &Role) -> usize {
    role.key_ids
        .iter()
        .filter(|id| root.key(id).is_some_and(|k| doc.signed_by(id, &k)))
        .count()
}

fn count_role(
    doc: &SignedDoc,
    root: &Root,
    name: RoleName,
    what: &'static str,
) -> Result<(), TrustRejection> {
    let role = root.roles.get(name);
    let valid = valid_signers(doc, root, role);
    if valid < role.threshold as usize {
        return Err(TrustRejection::BelowThreshold {
            what,
            role: name,
            valid,
            threshold: role.threshold,
        });
    }
    Ok(())
}
