//! A session's transport security: the TLS identity, zenoh's access control by certificate
//! name ([`Access`]), the endpoints it accepts ([`Endpoint`]) and the explicit exception for
//! plain tcp off loopback.

use gaitcast_bundle::TlsIdentity;
use gaitcast_bundle::tls::{LAB_COMMON_NAME, suit_common_name};

use crate::error::{BridgeError, Result};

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
    /// open ([`NetConfig::warnings`](super::NetConfig::warnings)).
    pub insecure_plain_tcp: bool,
    /// The revocation list every handshake checks, instead of the CA's `crl.pem` beside its
    /// certificate (a suit in root mode: the one in its state folder, which the lab renews).
    pub crl: Option<std::path::PathBuf>,
}

impl Security {
    /// TLS with `identity` and the access rules of `access`.
    pub fn tls(identity: TlsIdentity, access: Access) -> Self {
        Self {
            tls: Some(identity),
            access: Some(access),
            insecure_plain_tcp: false,
            crl: None,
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
    /// the lab sends a suit nothing but that suit's `model` and `trust`. Other lab sessions (common name
    /// `gaitcast-lab`) may do anything under `gaitcast/`.
    Lab { suits: Vec<String> },
    /// A suit's session: only the lab may put (or answer with) the suit's `model` and `trust` and ask for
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

    pub(super) fn check_matches(&self, common_name: &str) -> Result<()> {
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
                        // ... and of data, only the suit's model and trust messages.
                        rule(
                            format!("{device}-gets"),
                            "egress",
                            DATA,
                            vec![suit_key(device, "model"), suit_key(device, "trust")],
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
                        vec![suit_key(device, "model"), suit_key(device, "trust")],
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
