//! The zenoh side: session configuration and the key layout.
//!
//! Every session gaitcast opens is a zenoh **peer** with multicast and gossip scouting off, so
//! it talks only to the endpoints it is given: nothing is discovered, nothing leaves the
//! configured addresses. The defaults are loopback: the lab listens on `tcp/127.0.0.1:7447`
//! and a suit connects there. A real lab network sets other endpoints (`--listen`,
//! `--connect`).
//!
//! Off loopback, a link must be TLS with mutual authentication ([`Security`]): `tls/<host>:
//! <port>` endpoints with the lab's CA, the session's own certificate and key
//! ([`TlsIdentity`], from `gaitcast keys tls-ca` / `tls-cert`). Both ends present a
//! certificate signed by the CA (zenoh's `enable_mtls`) and a connecting end checks the
//! listener's certificate against the endpoint's host (`verify_name_on_connect`). A plain
//! `tcp/` endpoint whose host is not loopback (`127.0.0.0/8`, `::1`, `localhost`) is refused
//! unless [`Security::insecure_plain_tcp`] is set, and then warned about every time a session
//! opens ([`NetConfig::warnings`], which [`crate::Lab::warnings`] and
//! [`crate::SuitNode::warnings`] keep for the program to show; this crate prints nothing).
//! With a TLS identity, the session also runs zenoh's access control ([`Access`]): by the
//! other end's certificate common name, a suit may only publish on its own
//! `ack`, `modes` and `status` keys, and only the lab on a suit's `model` key.
//!
//! The key layout ([`SuitKeys`]) and the JSON messages ([`Ack`], [`SuitStatus`],
//! [`StepMessage`], [`ImuMessage`]) are described, with the bundle's binary format, in the
//! crate's [wire documentation](crate#wire).

use serde::{Deserialize, Serialize};

use crate::error::{BridgeError, Result};
use gaitcast_bundle::DeviceName;
use gaitcast_bundle::tls::{LAB_COMMON_NAME, suit_common_name};
use gaitcast_bundle::{AckClaim, StatusClaim, SuitKey, TlsIdentity};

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

    /// Checks the endpoints without TLS or exceptions ([`Security::default`]): loopback
    /// `tcp/<host>:<port>`, at least one.
    pub fn check(&self) -> Result<()> {
        self.check_with(&Security::default())
    }

    /// Checks the endpoints against `security`: `tcp/<host>:<port>` or `tls/<host>:<port>`, at
    /// least one; `tcp/` off loopback only with `insecure_plain_tcp`, `tls/` only with a TLS
    /// identity.
    pub fn check_with(&self, security: &Security) -> Result<()> {
        if self.listen.is_empty() && self.connect.is_empty() {
            return Err(BridgeError::Config(
                "no endpoint: give at least one listen or connect endpoint".into(),
            ));
        }
        for endpoint in self.listen.iter().chain(&self.connect) {
            let parsed = Endpoint::parse(endpoint)?;
            match parsed.protocol {
                Protocol::Tcp if !parsed.is_loopback() && !security.insecure_plain_tcp => {
                    return Err(BridgeError::Config(format!(
                        "endpoint {endpoint:?}: plain tcp off loopback carries gait data \
                         unencrypted and unauthenticated; use tls/{} with a TLS identity \
                         (--tls-dir, from `gaitcast keys tls-ca` and `gaitcast keys tls-cert`), \
                         or give --insecure-plain-tcp to accept the risk",
                        parsed.address
                    )));
                }
                Protocol::Tls if security.tls.is_none() => {
                    return Err(BridgeError::Config(format!(
                        "endpoint {endpoint:?}: a tls endpoint needs a TLS identity: the lab's \
                         CA, this side's certificate and key (--tls-dir, or --tls-ca, \
                         --tls-cert and --tls-key)"
                    )));
                }
                _ => {}
            }
        }
        Ok(())
    }

    /// The warnings a session with these endpoints deserves: each plain tcp endpoint off
    /// loopback accepted by `insecure_plain_tcp` (without it they are errors, not warnings).
    pub fn warnings(&self, security: &Security) -> Vec<String> {
        if !security.insecure_plain_tcp {
            return Vec::new();
        }
        self.listen
            .iter()
            .chain(&self.connect)
            .filter_map(|e| Endpoint::parse(e).ok().map(|p| (e, p)))
            .filter(|(_, p)| p.protocol == Protocol::Tcp && !p.is_loopback())
            .map(|(e, _)| {
                format!(
                    "warning: {e}: plain tcp off loopback (--insecure-plain-tcp): gait data and \
                     acks cross the network unencrypted, and anyone who reaches it can connect"
                )
            })
            .collect()
    }

    /// The zenoh configuration: peer mode, no multicast or gossip scouting, these endpoints.
    pub fn zenoh_config(&self) -> Result<zenoh::Config> {
        self.zenoh_config_with(None)
    }

    /// [`zenoh_config`](Self::zenoh_config) with the largest message zenoh reassembles
    /// (`transport/link/rx/max_message_size`, 1 GiB by default) set to `max_message` bytes:
    /// a larger message is dropped by zenoh before it reaches the application.
    pub fn zenoh_config_with(&self, max_message: Option<usize>) -> Result<zenoh::Config> {
        self.zenoh_config_secure(&Security::default(), max_message)
    }

    /// The zenoh configuration with `security`: the TLS identity under
    /// `transport/link/tls/` (root CA, the same certificate and key to listen and to connect,
    /// `enable_mtls`, `verify_name_on_connect`, `close_link_on_expiration`), and with an
    /// [`Access`] zenoh's `access_control`.
    pub fn zenoh_config_secure(
        &self,
        security: &Security,
        max_message: Option<usize>,
    ) -> Result<zenoh::Config> {
        self.check_with(security)?;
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
        let mut tls = Vec::new();
        if let Some(identity) = &security.tls {
            let check = identity.check()?;
            let path = |p: &std::path::Path| {
                serde_json::to_string(&p.display().to_string()).unwrap_or_default()
            };
            tls = vec![
                ("transport/link/tls/root_ca_certificate", path(&identity.ca)),
                (
                    "transport/link/tls/listen_certificate",
                    path(&identity.cert),
                ),
                ("transport/link/tls/listen_private_key", path(&identity.key)),
                (
                    "transport/link/tls/connect_certificate",
                    path(&identity.cert),
                ),
                (
                    "transport/link/tls/connect_private_key",
                    path(&identity.key),
                ),
                ("transport/link/tls/enable_mtls", "true".into()),
                ("transport/link/tls/verify_name_on_connect", "true".into()),
                // A link ends when the other side's certificate expires.
                ("transport/link/tls/close_link_on_expiration", "true".into()),
            ];
            if let Some(access) = &security.access {
                access.check_matches(&check.common_name)?;
                tls.push(("access_control", access.zenoh_json()));
            }
        }
        for (key, value) in settings.into_iter().chain(limit).chain(tls) {
            config
                .insert_json5(key, &value)
                .map_err(|e| BridgeError::Config(format!("zenoh {key} = {value}: {e}")))?;
        }
        Ok(config)
    }

    /// Opens a zenoh session with [`zenoh_config`](Self::zenoh_config).
    pub fn open(&self) -> Result<zenoh::Session> {
        self.open_secure(&Security::default(), None)
    }

    /// Opens a session that receives no message over `max_message` bytes (a suit: its bundle
    /// limit and some slack).
    pub fn open_with_max_message(&self, max_message: usize) -> Result<zenoh::Session> {
        self.open_secure(&Security::default(), Some(max_message))
    }

    /// Opens a session with `security` ([`zenoh_config_secure`](Self::zenoh_config_secure)).
    /// It prints nothing: whoever starts a session over plain tcp off loopback must be told
    /// so, every time, by showing [`warnings`](Self::warnings) (as [`crate::Lab`] and
    /// [`crate::SuitNode`] keep them).
    pub fn open_secure(
        &self,
        security: &Security,
        max_message: Option<usize>,
    ) -> Result<zenoh::Session> {
        use zenoh::Wait;
        let config = self.zenoh_config_secure(security, max_message)?;
        zenoh::open(config)
            .wait()
            .map_err(BridgeError::zenoh(format!(
                "open a session (listen {:?}, connect {:?})",
                self.listen, self.connect
            )))
    }
}

/// The transport security of a session: TLS identity, access control, and the explicit
/// exception for plain tcp off loopback.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Security {
    /// The CA, own certificate and key for `tls/` endpoints (required by them).
    pub tls: Option<TlsIdentity>,
    /// Who may publish and subscribe what on this session (with `tls` only: without a
    /// certificate there is no name to match).
    pub access: Option<Access>,
    /// Accept `tcp/` endpoints off loopback (`--insecure-plain-tcp`); warned about at every
    /// open ([`NetConfig::warnings`]).
    pub insecure_plain_tcp: bool,
}

impl Security {
    /// TLS with `identity` and the access rules of `access`.
    pub fn tls(identity: TlsIdentity, access: Access) -> Self {
        Self {
            tls: Some(identity),
            access: Some(access),
            insecure_plain_tcp: false,
        }
    }
}

/// The two transports gaitcast builds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Protocol {
    Tcp,
    Tls,
}

/// A parsed endpoint: `tcp/<host>:<port>` or `tls/<host>:<port>` (zenoh's `?` metadata and
/// `#` configuration suffixes are allowed and ignored here).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Endpoint {
    pub protocol: Protocol,
    /// `<host>:<port>`.
    pub address: String,
    pub host: String,
    pub port: u16,
}

impl Endpoint {
    pub fn parse(endpoint: &str) -> Result<Self> {
        let (protocol, rest) = if let Some(rest) = endpoint.strip_prefix("tcp/") {
            (Protocol::Tcp, rest)
        } else if let Some(rest) = endpoint.strip_prefix("tls/") {
            (Protocol::Tls, rest)
        } else {
            return Err(BridgeError::Config(format!(
                "endpoint {endpoint:?}: only tcp/<host>:<port> and tls/<host>:<port> endpoints \
                 are built in"
            )));
        };
        let address = rest.split(['?', '#']).next().unwrap_or_default();
        let parsed = address.rsplit_once(':').and_then(|(host, port)| {
            let port = port.parse::<u16>().ok()?;
            (!host.is_empty()).then(|| (host.to_string(), port))
        });
        let Some((host, port)) = parsed else {
            return Err(BridgeError::Config(format!(
                "endpoint {endpoint:?}: expected tcp/<host>:<port> or tls/<host>:<port>"
            )));
        };
        Ok(Self {
            protocol,
            address: address.to_string(),
            host,
            port,
        })
    }

    /// Whether the host is loopback: `localhost`, `127.0.0.0/8` or `::1` (bracketed or not).
    /// A name other than `localhost` is not resolved and counts as off loopback.
    pub fn is_loopback(&self) -> bool {
        let host = self.host.trim_start_matches('[').trim_end_matches(']');
        host.eq_ignore_ascii_case("localhost")
            || host
                .parse::<std::net::IpAddr>()
                .is_ok_and(|ip| ip.is_loopback())
    }
}

/// Who may publish what: zenoh's access control on one session, matched on the certificate
/// common name of the other end of each link (`gaitcast-lab`, `gaitcast-suit-<device>`).
/// Everything not allowed is denied (`default_permission: deny`), including links without a
/// certificate.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Access {
    /// The lab's session, for the suits named: each suit may publish its own `ack` and
    /// `modes`, answer for its own `status`, and subscribe to and ask for its own keys only;
    /// the lab sends a suit nothing but that suit's `model`. Other lab sessions (common name
    /// `gaitcast-lab`) may do anything under `gaitcast/`.
    Lab { suits: Vec<String> },
    /// A suit's session: only the lab may put (or answer with) the suit's `model` and ask for
    /// its status; the suit sends the lab only its own `ack`, `modes` and `status`. IMU samples
    /// on its `imu` key are taken from any link (they come from the suit's own sensors).
    Suit { device: String },
}

impl Access {
    /// The common name the session's own certificate must carry: `gaitcast-lab` for the lab,
    /// `gaitcast-suit-<device>` for a suit (the other end's rules are written for it).
    pub fn own_common_name(&self) -> String {
        match self {
            Self::Lab { .. } => LAB_COMMON_NAME.to_string(),
            Self::Suit { device } => suit_common_name(device),
        }
    }

    fn check_matches(&self, common_name: &str) -> Result<()> {
        let expected = self.own_common_name();
        if common_name != expected {
            return Err(BridgeError::Config(format!(
                "the TLS certificate is for {common_name:?}, but this session is {expected:?} \
                 (the other side's access control would deny it): use {expected}'s certificate"
            )));
        }
        Ok(())
    }

    /// zenoh's `access_control` section, as JSON.
    pub fn zenoh_json(&self) -> String {
        let mut rules = Vec::new();
        let mut subjects = Vec::new();
        let mut policies = Vec::new();
        let mut rule = |id: String, flow: &str, messages: &[&str], keys: Vec<String>| {
            rules.push(serde_json::json!({
                "id": id, "permission": "allow", "flows": [flow],
                "messages": messages, "key_exprs": keys,
            }));
            id
        };
        const CONTROL: &[&str] = &[
            "declare_subscriber",
            "declare_queryable",
            "query",
            "liveliness_token",
            "declare_liveliness_subscriber",
            "liveliness_query",
        ];
        const DATA: &[&str] = &["put", "delete", "reply"];
        let suit_key = |device: &str, leaf: &str| format!("gaitcast/suits/{device}/{leaf}");
        match self {
            Self::Lab { suits } => {
                let all = CONTROL.iter().chain(DATA).copied().collect::<Vec<_>>();
                let lab_in = rule("lab-in".into(), "ingress", &all, vec!["gaitcast/**".into()]);
                let lab_out = rule("lab-out".into(), "egress", &all, vec!["gaitcast/**".into()]);
                subjects.push(serde_json::json!({
                    "id": "lab", "cert_common_names": [LAB_COMMON_NAME],
                }));
                policies.push(serde_json::json!({
                    "id": "lab", "rules": [lab_in, lab_out], "subjects": ["lab"],
                }));
                for device in suits {
                    let ids = [
                        // What the suit declares and asks, about itself only.
                        rule(
                            format!("{device}-asks"),
                            "ingress",
                            CONTROL,
                            vec![format!("gaitcast/suits/{device}/**")],
                        ),
                        // What the suit says: its acks, steps and status.
                        rule(
                            format!("{device}-says"),
                            "ingress",
                            DATA,
                            ["ack", "modes", "status"]
                                .iter()
                                .map(|l| suit_key(device, l))
                                .collect(),
                        ),
                        // The lab's own declarations and queries reach the suit ...
                        rule(
                            format!("{device}-hears"),
                            "egress",
                            CONTROL,
                            vec!["gaitcast/**".into()],
                        ),
                        // ... and of data, only the suit's model.
                        rule(
                            format!("{device}-gets"),
                            "egress",
                            DATA,
                            vec![suit_key(device, "model")],
                        ),
                    ];
                    let subject = format!("suit-{device}");
                    subjects.push(serde_json::json!({
                        "id": subject, "cert_common_names": [suit_common_name(device)],
                    }));
                    policies.push(serde_json::json!({
                        "id": subject, "rules": ids, "subjects": [subject],
                    }));
                }
            }
            Self::Suit { device } => {
                let ids = [
                    rule(
                        "lab-asks".into(),
                        "ingress",
                        CONTROL,
                        vec!["gaitcast/**".into()],
                    ),
                    rule(
                        "lab-says".into(),
                        "ingress",
                        DATA,
                        vec![suit_key(device, "model")],
                    ),
                    rule(
                        "suit-asks".into(),
                        "egress",
                        CONTROL,
                        vec![format!("gaitcast/suits/{device}/**")],
                    ),
                    rule(
                        "suit-says".into(),
                        "egress",
                        DATA,
                        ["ack", "modes", "status"]
                            .iter()
                            .map(|l| suit_key(device, l))
                            .collect(),
                    ),
                ];
                subjects.push(serde_json::json!({
                    "id": "lab", "cert_common_names": [LAB_COMMON_NAME],
                }));
                policies.push(serde_json::json!({
                    "id": "lab", "rules": ids, "subjects": ["lab"],
                }));
                let imu_in = rule(
                    "imu-in".into(),
                    "ingress",
                    &["put"],
                    vec![suit_key(device, "imu")],
                );
                let imu_sub = rule(
                    "imu-sub".into(),
                    "egress",
                    &["declare_subscriber"],
                    vec![suit_key(device, "imu")],
                );
                // No property: every link, with a certificate or without.
                subjects.push(serde_json::json!({"id": "anyone"}));
                policies.push(serde_json::json!({
                    "id": "imu", "rules": [imu_in, imu_sub], "subjects": ["anyone"],
                }));
            }
        }
        serde_json::json!({
            "enabled": true,
            "default_permission": "deny",
            "rules": rules,
            "subjects": subjects,
            "policies": policies,
        })
        .to_string()
    }
}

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
    /// The `nonce` parameter of the query answered (null: the query had none).
    #[serde(default)]
    pub nonce: Option<String>,
    /// The id of the suit key that signed the status (null: unsigned).
    #[serde(default)]
    pub key_id: Option<String>,
    /// The suit key's ed25519 signature, hex, of [`SuitStatus::claim`] (null: unsigned).
    #[serde(default)]
    pub signature: Option<String>,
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
    fn plain_tcp_off_loopback_needs_the_flag_and_tls_needs_an_identity() {
        let net = |e: &str| NetConfig {
            listen: vec![e.to_string()],
            connect: vec![],
        };
        let plain = Security::default();
        for loopback in [
            "tcp/127.0.0.1:7447",
            "tcp/127.3.4.5:1",
            "tcp/localhost:7447",
            "tcp/[::1]:7447",
            "tcp/127.0.0.1:7447#iface=lo",
        ] {
            net(loopback).check_with(&plain).expect(loopback);
            assert!(net(loopback).warnings(&plain).is_empty(), "{loopback}");
        }
        let insecure = Security {
            insecure_plain_tcp: true,
            ..Security::default()
        };
        for off in [
            "tcp/0.0.0.0:7447",
            "tcp/10.0.0.2:7447",
            "tcp/lab.example:7447",
            "tcp/[::]:1",
        ] {
            let e = net(off).check_with(&plain).expect_err(off).to_string();
            assert!(e.contains(off) && e.contains("--insecure-plain-tcp"), "{e}");
            net(off).check_with(&insecure).expect(off);
            let warnings = net(off).warnings(&insecure);
            assert_eq!(warnings.len(), 1, "{off}");
            assert!(warnings[0].starts_with("warning:"), "{warnings:?}");
        }
        let e = net("tls/10.0.0.2:7447")
            .check_with(&plain)
            .expect_err("tls");
        assert!(e.to_string().contains("--tls-dir"), "{e}");
        let with_tls = Security {
            tls: Some(TlsIdentity::lab(std::path::Path::new("keys/tls"))),
            ..Security::default()
        };
        net("tls/10.0.0.2:7447").check_with(&with_tls).expect("tls");
        assert!(net("tls/10.0.0.2:7447").warnings(&with_tls).is_empty());
    }

    #[test]
    fn access_rules_are_zenoh_configuration_and_name_each_suit() {
        for access in [
            Access::Lab {
                suits: vec!["suit-1".into(), "suit-2".into()],
            },
            Access::Suit {
                device: "suit-1".into(),
            },
        ] {
            let json = access.zenoh_json();
            let mut config = zenoh::Config::default();
            config
                .insert_json5("access_control", &json)
                .unwrap_or_else(|e| panic!("{json}: {e}"));
            let back = config.get_json("access_control").expect("read back");
            assert!(back.contains("\"default_permission\":\"deny\""), "{back}");
            assert!(back.contains("gaitcast-lab"), "{back}");
        }
        let lab = Access::Lab {
            suits: vec!["suit-1".into(), "suit-2".into()],
        }
        .zenoh_json();
        for cn in ["gaitcast-suit-suit-1", "gaitcast-suit-suit-2"] {
            assert!(lab.contains(cn), "{lab}");
        }
        // suit-2 may say things on its own keys only.
        assert!(lab.contains("gaitcast/suits/suit-2/ack"), "{lab}");
        let suit = Access::Suit {
            device: "suit-1".into(),
        }
        .zenoh_json();
        assert!(!suit.contains("suit-2"), "{suit}");
        assert!(suit.contains("gaitcast/suits/suit-1/model"), "{suit}");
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
