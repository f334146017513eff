//! The documents of the root of trust and their signed envelope, as they travel (JSON).

use std::collections::BTreeMap;

use ed25519_dalek::{Signature, VerifyingKey};
use serde::{Deserialize, Serialize};

use crate::keys::{LabKey, key_id};

/// The `type` of a root document.
pub const ROOT_TYPE: &str = "gaitcast-root";
/// The `type` of a timestamp statement.
pub const TIMESTAMP_TYPE: &str = "gaitcast-timestamp";
/// The version of these documents' format.
pub const SPEC_VERSION: u32 = 1;

/// A document and its signatures: `signed` is the document's JSON text, and each signature
/// is an ed25519 signature of exactly those bytes.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SignedDoc {
    pub signed: String,
    pub signatures: Vec<DocSignature>,
}

/// One signature of a [`SignedDoc`].
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DocSignature {
    /// The signing key's id ([`key_id`]).
    pub key_id: String,
    /// 64 bytes, hex.
    pub signature: String,
}

impl SignedDoc {
    /// The signature by `key_id` that is `public`'s strict signature of `signed`, if any.
    pub(crate) fn signed_by(&self, key_id: &str, public: &VerifyingKey) -> bool {
        self.signatures.iter().any(|s| {
            s.key_id == key_id
                && hex::decode(&s.signature)
                    .ok()
                    .and_then(|b| <[u8; 64]>::try_from(b).ok())
                    .is_some_and(|b| {
                        public
                            .verify_strict(self.signed.as_bytes(), &Signature::from_bytes(&b))
                            .is_ok()
                    })
        })
    }

    /// Adds `key`'s signature (a key already signed is not added twice).
    pub fn add_signature(&mut self, key: &LabKey) {
        let id = key.id();
        if self.signatures.iter().any(|s| s.key_id == id) {
            return;
        }
        self.signatures.push(DocSignature {
            key_id: id,
            signature: hex::encode(key.sign(self.signed.as_bytes()).to_bytes()),
        });
    }

    /// The document's JSON bytes, for files and the wire.
    pub fn to_json(&self) -> Vec<u8> {
        serde_json::to_vec_pretty(self).unwrap_or_default()
    }

    /// Reads a signed document from JSON.
    pub fn from_json(bytes: &[u8]) -> Result<Self, String> {
        serde_json::from_slice(bytes).map_err(|e| e.to_string())
    }
}

/// Signs `document` with each of `keys`.
pub fn sign_doc(document: &impl Serialize, keys: &[&LabKey]) -> SignedDoc {
    let mut doc = SignedDoc {
        signed: serde_json::to_string(document).unwrap_or_default(),
        signatures: Vec::new(),
    };
    for key in keys {
        doc.add_signature(key);
    }
    doc
}

/// The three roles a root names.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum RoleName {
    Root,
    Publish,
    Timestamp,
}

impl RoleName {
    pub const ALL: [RoleName; 3] = [Self::Root, Self::Publish, Self::Timestamp];

    pub fn name(self) -> &'static str {
        match self {
            Self::Root => "root",
            Self::Publish => "publish",
            Self::Timestamp => "timestamp",
        }
    }

    /// `root`, `publish` or `timestamp`.
    pub fn parse(text: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|r| r.name() == text)
    }
}

impl std::fmt::Display for RoleName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Keys of one role and how many of them must sign.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Role {
    pub key_ids: Vec<String>,
    pub threshold: u32,
}

/// The roles of a root.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Roles {
    pub root: Role,
    pub publish: Role,
    pub timestamp: Role,
}

impl Roles {
    pub fn get(&self, name: RoleName) -> &Role {
        match name {
            RoleName::Root => &self.root,
            RoleName::Publish => &self.publish,
            RoleName::Timestamp => &self.timestamp,
        }
    }

    pub fn get_mut(&mut self, name: RoleName) -> &mut Role {
        match name {
            RoleName::Root => &mut self.root,
            RoleName::Publish => &mut self.publish,
            RoleName::Timestamp => &mut self.timestamp,
        }
    }
}

/// The root document (see the [module docs](super)).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Root {
    /// [`ROOT_TYPE`].
    #[serde(rename = "type")]
    pub kind: String,
    /// [`SPEC_VERSION`].
    pub spec_version: u32,
    /// 1 for the first root, one higher at every update.
    pub version: u64,
    /// Seconds since the Unix epoch after which the lab no longer signs with this root and a
    /// suit with a clock refuses it as a new root.
    pub expires_at_unix: u64,
    /// Every key a role names: key id → ed25519 public key, hex.
    pub keys: BTreeMap<String, String>,
    pub roles: Roles,
    /// The lab's suits: device name → the suit's own public key (hex), which signs its acks.
    /// A suit not listed is withdrawn: the lab counts none of its acks.
    pub suits: BTreeMap<String, String>,
}

impl Root {
    /// The public key of `id`, if the root lists it and it is a valid ed25519 key.
    pub fn key(&self, id: &str) -> Option<VerifyingKey> {
        parse_public(self.keys.get(id)?)
    }

    /// The ack key of a suit the root lists.
    pub fn suit_key(&self, device: &str) -> Option<VerifyingKey> {
        parse_public(self.suits.get(device)?)
    }

    /// Adds `public` to the root's keys, returning its id.
    pub fn add_key(&mut self, public: &VerifyingKey) -> String {
        let id = key_id(public);
        self.keys.insert(id.clone(), hex::encode(public.as_bytes()));
        id
    }

    /// Drops keys no role names any more.
    pub fn prune_keys(&mut self) {
        let used: Vec<String> = RoleName::ALL
            .iter()
            .flat_map(|r| self.roles.get(*r).key_ids.clone())
            .collect();
        self.keys.retain(|id, _| used.contains(id));
    }
}

/// What a timestamp statement announces for one device.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Announced {
    /// The newest bundle's sequence.
    pub sequence: u64,
    /// The model the newest bundle carries (a bundle cannot quote its own sha256: it carries
    /// the statement).
    pub model_id: String,
}

/// The lab's freshness statement (see the [module docs](super)).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Timestamp {
    /// [`TIMESTAMP_TYPE`].
    #[serde(rename = "type")]
    pub kind: String,
    pub spec_version: u32,
    /// The version of the root whose timestamp role signed it.
    pub root_version: u64,
    /// One higher at every statement the lab issues; a suit refuses one not above the last it
    /// accepted.
    pub counter: u64,
    /// RFC 3339, for people (a suit does not trust its clock to judge it).
    pub issued_at: String,
    /// Device → the newest bundle published to it.
    pub devices: BTreeMap<String, Announced>,
}

/// The trust a bundle header or a `trust` message carries.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrustMaterial {
    /// Roots, oldest first; a suit applies those above its own version, in order.
    #[serde(default)]
    pub roots: Vec<SignedDoc>,
    /// The newest timestamp statement.
    #[serde(default)]
    pub timestamp: Option<SignedDoc>,
    /// The lab CA's revocation list (PEM), which a suit keeps when its CA signed it and it is
    /// newer than the one it has: its TLS connections check it from the next one on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub crl: Option<String>,
}

pub(crate) fn parse_public(hex_key: &str) -> Option<VerifyingKey> {
    let bytes: [u8; 32] = hex::decode(hex_key).ok()?.try_into().ok()?;
    VerifyingKey::from_bytes(&bytes).ok()
}
