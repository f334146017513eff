//! The zenoh side: session configuration and the key layout.
//!
//! Every session gaitcast opens is a zenoh **peer** with multicast and gossip scouting off, so
//! it talks only to the endpoints it is given: nothing is discovered, nothing leaves the
//! configured addresses. The defaults are loopback: the lab listens on `tcp/127.0.0.1:7447`
//! and a suit connects there. A real lab network sets other endpoints (`--listen`,
//! `--connect`).
//!
//! The key layout ([`SuitKeys`]) and the JSON messages ([`Ack`], [`SuitStatus`],
//! [`StepMessage`], [`ImuMessage`]) are described, with the bundle's binary format, in the
//! crate's [wire documentation](crate#wire).

use serde::{Deserialize, Serialize};

use crate::error::{BridgeError, Result};
use gaitcast_bundle::{AckClaim, SuitKey};

/// The lab's default listening endpoint, and a suit's default peer.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";

/// Where a session listens and which peers it connects to.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct NetConfig {
    pub listen: Vec<String>,
    pub connect: Vec<String>,
}

impl NetConfig {
    /// The lab side: listen on loopback.
    pub fn lab() -> Self {
        Self {
            listen: vec![DEFAULT_ENDPOINT.into()],
            connect: vec![],
        }
    }

    /// A suit: connect to the lab on loopback.
    pub fn suit() -> Self {
        Self {
            listen: vec![],
            connect: vec![DEFAULT_ENDPOINT.into()],
        }
    }

    /// Checks the endpoints: `tcp/<host>:<port>`, at least one.
    pub fn check(&self) -> Result<()> {
        if self.listen.is_empty() && self.connect.is_empty() {
            return Err(BridgeError::Config(
                "no endpoint: give at least one listen or connect endpoint".into(),
            ));
        }
        for endpoint in self.listen.iter().chain(&self.connect) {
            let address = endpoint.strip_prefix("tcp/").ok_or_else(|| {
                BridgeError::Config(format!(
                    "endpoint {endpoint:?}: only tcp/<host>:<port> endpoints are built in"
                ))
            })?;
            let port_ok = address
                .rsplit_once(':')
                .is_some_and(|(host, port)| !host.is_empty() && port.parse::<u16>().is_ok());
            if !port_ok {
                return Err(BridgeError::Config(format!(
                    "endpoint {endpoint:?}: expected tcp/<host>:<port>"
                )));
            }
        }
        Ok(())
    }

    /// The zenoh configuration: peer mode, no multicast or gossip scouting, these endpoints.
    pub fn zenoh_config(&self) -> Result<zenoh::Config> {
        self.zenoh_config_with(None)
    }

    /// [`zenoh_config`](Self::zenoh_config) with the largest message zenoh reassembles
    /// (`transport/link/rx/max_message_size`, 1 GiB by default) set to `max_message` bytes:
    /// a larger message is dropped by zenoh before it reaches the application.
    pub fn zenoh_config_with(&self, max_message: Option<usize>) -> Result<zenoh::Config> {
        self.check()?;
        let mut config = zenoh::Config::default();
        let json = |v: &[String]| serde_json::to_string(v).unwrap_or_else(|_| "[]".into());
        let settings = [
            ("mode", "\"peer\"".to_string()),
            ("scouting/multicast/enabled", "false".to_string()),
            ("scouting/gossip/enabled", "false".to_string()),
            ("listen/endpoints", json(&self.listen)),
            ("connect/endpoints", json(&self.connect)),
            // Wait at most half a second for the peers at open, then keep retrying in the
            // background rather than failing: a suit may start before the lab, and the other
            // way round. (With 0, zenoh tries once and never again.)
            ("connect/timeout_ms", "500".to_string()),
            ("connect/exit_on_failure", "false".to_string()),
            (
                "connect/retry",
                "{\"period_init_ms\": 100, \"period_max_ms\": 1000, \"period_increase_factor\": 2}"
                    .to_string(),
            ),
        ];
        let limit = max_message.map(|m| ("transport/link/rx/max_message_size", m.to_string()));
        for (key, value) in settings.into_iter().chain(limit) {
            config
                .insert_json5(key, &value)
                .map_err(|e| BridgeError::Config(format!("zenoh {key} = {value}: {e}")))?;
        }
        Ok(config)
    }

    /// Opens a zenoh session with [`zenoh_config`](Self::zenoh_config).
    pub fn open(&self) -> Result<zenoh::Session> {
        self.open_config(self.zenoh_config()?)
    }

    /// Opens a session that receives no message over `max_message` bytes (a suit: its bundle
    /// limit and some slack).
    pub fn open_with_max_message(&self, max_message: usize) -> Result<zenoh::Session> {
        self.open_config(self.zenoh_config_with(Some(max_message))?)
    }

    fn open_config(&self, config: zenoh::Config) -> Result<zenoh::Session> {
        use zenoh::Wait;
        zenoh::open(config)
            .wait()
            .map_err(BridgeError::zenoh(format!(
                "open a session (listen {:?}, connect {:?})",
                self.listen, self.connect
            )))
    }
}

/// The keys of one suit.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SuitKeys {
    device: String,
}

impl SuitKeys {
    /// Checks the device name: 1–64 letters, digits, `-` or `_` (no key-expression syntax).
    pub fn new(device: &str) -> Result<Self> {
        let ok = !device.is_empty()
            && device.len() <= 64
            && device
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
        if !ok {
            return Err(BridgeError::Config(format!(
                "device name {device:?}: use 1 to 64 letters, digits, '-' or '_'"
            )));
        }
        Ok(Self {
            device: device.to_string(),
        })
    }

    pub fn device(&self) -> &str {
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
}

impl Ack {
    /// What the signature covers: device, bundle sha256, sequence, `accepted` and `code`.
    pub fn claim(&self) -> AckClaim<'_> {
        AckClaim {
            device: &self.device,
            bundle_sha256: &self.bundle_sha256,
            sequence: self.sequence,
            accepted: self.accepted,
            code: &self.code,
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
}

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sessions_are_peers_without_scouting_on_loopback() {
        for net in [NetConfig::lab(), NetConfig::suit()] {
            let config = net.zenoh_config().expect("config");
            let get = |key: &str| config.get_json(key).expect(key);
            assert_eq!(get("mode"), "\"peer\"");
            assert_eq!(get("scouting/multicast/enabled"), "false");
            assert_eq!(get("scouting/gossip/enabled"), "false");
            let endpoints = format!("{}{}", get("listen/endpoints"), get("connect/endpoints"));
            assert!(endpoints.contains("tcp/127.0.0.1:7447"), "{endpoints}");
        }
        let lab = NetConfig::lab().zenoh_config().expect("lab");
        assert_eq!(lab.get_json("connect/endpoints").expect("connect"), "[]");
        // A suit's session reassembles no message over its limit (zenoh's key, checked here
        // against the zenoh version built; its default is 1 GiB).
        let key = "transport/link/rx/max_message_size";
        assert_eq!(lab.get_json(key).expect(key), (1usize << 30).to_string());
        let suit = NetConfig::suit()
            .zenoh_config_with(Some(16 << 20))
            .expect("suit");
        assert_eq!(suit.get_json(key).expect(key), (16usize << 20).to_string());
    }

    #[test]
    fn bad_endpoints_and_device_names_are_refused() {
        let bad = NetConfig {
            listen: vec!["udp/127.0.0.1:1".into()],
            connect: vec![],
        };
        assert!(
            bad.check()
                .expect_err("udp")
                .to_string()
                .contains("udp/127.0.0.1:1")
        );
        let bad = NetConfig {
            listen: vec!["tcp/127.0.0.1".into()],
            connect: vec![],
        };
        assert!(bad.check().is_err());
        let none = NetConfig {
            listen: vec![],
            connect: vec![],
        };
        assert!(none.check().is_err());
        for name in ["", "a/b", "suit*", "x?y", &"x".repeat(65)] {
            assert!(SuitKeys::new(name).is_err(), "{name:?}");
        }
        let keys = SuitKeys::new("suit-01").expect("ok");
        assert_eq!(keys.model(), "gaitcast/suits/suit-01/model");
        assert_eq!(keys.ack(), "gaitcast/suits/suit-01/ack");
    }
}
