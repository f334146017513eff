//! What crosses the network: the key layout of one suit ([`SuitKeys`]) and the JSON messages
//! ([`Ack`], [`SuitStatus`], [`StepMessage`], [`ImuMessage`]), field for field as the crate's
//! [wire documentation](crate#wire) describes them.

use serde::{Deserialize, Serialize};

use crate::error::Result;
use gaitcast_bundle::DeviceName;
use gaitcast_bundle::{AckClaim, StatusClaim, SuitKey};

/// The keys of one suit.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SuitKeys {
    device: DeviceName,
}

impl SuitKeys {
    /// The keys of `device` (checked by the one rule of [`DeviceName`]: no key-expression
    /// syntax).
    pub fn new(device: &str) -> Result<Self> {
        Ok(Self::of(&DeviceName::new(device)?))
    }

    /// The keys of a checked device name.
    pub fn of(device: &DeviceName) -> Self {
        Self {
            device: device.clone(),
        }
    }

    pub fn device(&self) -> &str {
        &self.device
    }

    /// The device name, checked.
    pub fn device_name(&self) -> &DeviceName {
        &self.device
    }

    fn key(&self, leaf: &str) -> String {
        format!("gaitcast/suits/{}/{leaf}", self.device)
    }

    pub fn model(&self) -> String {
        self.key("model")
    }
    pub fn ack(&self) -> String {
        self.key("ack")
    }
    pub fn modes(&self) -> String {
        self.key("modes")
    }
    pub fn status(&self) -> String {
        self.key("status")
    }
    pub fn imu(&self) -> String {
        self.key("imu")
    }
    pub fn trust(&self) -> String {
        self.key("trust")
    }
}

/// Every suit's status key, for a lab-side query.
pub const ALL_STATUS: &str = "gaitcast/suits/*/status";

/// A suit's answer to a bundle.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ack {
    pub device: String,
    /// The sha256 of the bytes received (computable even for garbage).
    pub bundle_sha256: String,
    /// The model id the manifest claims, when it could be read.
    pub model_id: Option<String>,
    pub accepted: bool,
    /// `accepted`, `already-serving`, or a rejection code.
    pub code: String,
    pub reason: String,
    /// The model the suit serves after handling the bundle.
    pub serving: Option<String>,
    pub at: String,
    /// The sequence of the manifest received (null when none could be read).
    #[serde(default)]
    pub sequence: Option<u64>,
    /// The id of the suit key that signed the ack (null: unsigned).
    #[serde(default)]
    pub key_id: Option<String>,
    /// The suit key's ed25519 signature, hex, of [`Ack::claim`] (null: unsigned).
    #[serde(default)]
    pub signature: Option<String>,
    /// The version of the root the suit trusts (null: a suit without a root).
    #[serde(default)]
    pub root_version: Option<u64>,
    /// The suit has seen no valid timestamp statement within its window.
    #[serde(default)]
    pub stale: bool,
}

impl Ack {
    /// An answer to bytes whose manifest was not read (a payload over the limit, a trust
    /// message): refused until the caller says otherwise, unsigned, at the time now.
    pub fn unread(device: &str, sha256: String, serving: Option<String>) -> Self {
        Self {
            device: device.to_string(),
            bundle_sha256: sha256,
            model_id: None,
            accepted: false,
            code: String::new(),
            reason: String::new(),
            serving,
            at: gaitcast_layout::now_rfc3339(),
            sequence: None,
            key_id: None,
            signature: None,
            root_version: None,
            stale: false,
        }
    }

    /// What the signature covers: device, bundle sha256, sequence, `accepted`, `code`,
    /// `root_version` and `stale`.
    pub fn claim(&self) -> AckClaim<'_> {
        AckClaim {
            device: &self.device,
            bundle_sha256: &self.bundle_sha256,
            sequence: self.sequence,
            accepted: self.accepted,
            code: &self.code,
            root_version: self.root_version,
            stale: self.stale,
        }
    }

    /// Signs the ack with the suit's key (sets `key_id` and `signature`).
    pub fn sign(&mut self, key: &SuitKey) {
        self.signature = Some(self.claim().sign(key));
        self.key_id = Some(key.id());
    }
}

/// A suit's state, answered on its status key.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuitStatus {
    pub device: String,
    pub model_id: Option<String>,
    pub bundle_sha256: Option<String>,
    pub since: Option<String>,
    pub accepted: u64,
    pub rejected: u64,
    pub samples: u64,
    /// The highest bundle sequence accepted (null while none was).
    #[serde(default)]
    pub highest_sequence: Option<u64>,
    /// Payloads over the bundle limit (refused before any parsing; counted in `rejected`).
    #[serde(default)]
    pub oversized: u64,
    /// Payloads dropped unanswered because the receive queue was full.
    #[serde(default)]
    pub dropped: u64,
    /// The `nonce` parameter of the query answered (null: the query had none).
    #[serde(default)]
    pub nonce: Option<String>,
    /// The id of the suit key that signed the status (null: unsigned).
    #[serde(default)]
    pub key_id: Option<String>,
    /// The suit key's ed25519 signature, hex, of [`SuitStatus::claim`] (null: unsigned).
    #[serde(default)]
    pub signature: Option<String>,
    /// The version of the root the suit trusts (null: a suit without a root).
    #[serde(default)]
    pub root_version: Option<u64>,
    /// The newest sequence the last valid timestamp statement announced for the suit (null:
    /// none seen); above `highest_sequence`, an update is announced but not received.
    #[serde(default)]
    pub announced_sequence: Option<u64>,
    /// The suit has seen no valid timestamp statement within its window.
    #[serde(default)]
    pub stale: bool,
}

impl SuitStatus {
    /// What the signature covers: every field but `key_id` and `signature`.
    pub fn claim(&self) -> StatusClaim<'_> {
        StatusClaim {
            device: &self.device,
            nonce: self.nonce.as_deref(),
            model_id: self.model_id.as_deref(),
            bundle_sha256: self.bundle_sha256.as_deref(),
            since: self.since.as_deref(),
            highest_sequence: self.highest_sequence,
            accepted: self.accepted,
            rejected: self.rejected,
            samples: self.samples,
            oversized: self.oversized,
            dropped: self.dropped,
            root_version: self.root_version,
            announced_sequence: self.announced_sequence,
            stale: self.stale,
        }
    }

    /// Signs the status with the suit's key (sets `key_id` and `signature`).
    pub fn sign(&mut self, key: &SuitKey) {
        self.signature = Some(self.claim().sign(key));
        self.key_id = Some(key.id());
    }
}

/// The largest query nonce a suit echoes (hex digits); a longer one is not signed over.
pub const MAX_NONCE_LEN: usize = 64;

/// A classified step, published on the modes key.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StepMessage {
    pub device: String,
    pub model_id: String,
    /// The sample index at T2, when the step was classified.
    pub k: u64,
    pub leg: String,
    pub t1: u64,
    pub t2: u64,
    pub t3: u64,
    pub class: String,
    pub probs: Vec<f32>,
    /// The assistance gain the reference generator applies for this step.
    pub gain: f32,
}

/// One IMU sample on the imu key: values by canonical column name
/// (`left_thigh_angle`, `right_thigh_angle`, `left_thigh_velocity`, `right_thigh_velocity`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuMessage {
    pub values: std::collections::BTreeMap<String, f32>,
}
