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
//! ([`TlsIdentity`](gaitcast_bundle::TlsIdentity), from `gaitcast keys tls-ca` / `tls-cert`).
//! Both ends present a certificate signed by the CA (zenoh's `enable_mtls`) and a connecting
//! end checks the listener's certificate against the endpoint's host
//! (`verify_name_on_connect`). A plain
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
//!
//! The rooms: this module the session's configuration ([`NetConfig`]), `security` the
//! transport's security ([`Security`], [`Endpoint`], [`Access`]), `wire` the keys and the
//! messages.

mod security;
#[cfg(test)]
mod tests;
mod wire;

use serde::{Deserialize, Serialize};

use crate::error::{BridgeError, Result};

pub use security::{Access, Endpoint, Protocol, Security};
pub use wire::{ALL_STATUS, Ack, ImuMessage, MAX_NONCE_LEN, StepMessage, SuitKeys, SuitStatus};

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
        let (listen, connect) = match &security.tls {
            Some(identity) => {
                let suffix = tls_endpoint_config(identity, security.crl.as_deref())?;
                let with = |v: &[String]| -> Vec<String> {
                    v.iter().map(|e| with_tls_config(e, &suffix)).collect()
                };
                (with(&self.listen), with(&self.connect))
            }
            None => (self.listen.clone(), self.connect.clone()),
        };
        let settings = [
            ("mode", "\"peer\"".to_string()),
            ("scouting/multicast/enabled", "false".to_string()),
            ("scouting/gossip/enabled", "false".to_string()),
            ("listen/endpoints", json(&listen)),
            ("connect/endpoints", json(&connect)),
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

/// The endpoint configuration every `tls/` endpoint gets (options of the patched zenoh TLS
/// link, `patches/README.md`): trust only the lab's CA (`root_ca_only`), and check the other
/// side's certificate against the CA's revocation list at every handshake (`crl_file`, when
/// the CA's folder holds one, or `crl` says which).
pub fn tls_endpoint_config(
    identity: &gaitcast_bundle::TlsIdentity,
    crl: Option<&std::path::Path>,
) -> Result<String> {
    let mut config = "root_ca_only=true".to_string();
    if let Some(crl) = crl
        .map(std::path::Path::to_path_buf)
        .or_else(|| identity.crl())
    {
        let path = std::fs::canonicalize(&crl).unwrap_or(crl);
        let text = path.display().to_string();
        if text.contains([';', '#', '=', '?']) {
            return Err(BridgeError::Config(format!(
                "{text}: a revocation list's path may not hold ';', '#', '=' or '?' (zenoh's \
                 endpoint syntax)"
            )));
        }
        config.push_str(";crl_file=");
        config.push_str(&text);
    }
    Ok(config)
}

/// `endpoint` with `config` added to its zenoh configuration (after `#`), for `tls/` endpoints.
fn with_tls_config(endpoint: &str, config: &str) -> String {
    if !endpoint.starts_with("tls/") {
        return endpoint.to_string();
    }
    match endpoint.contains('#') {
        true => format!("{endpoint};{config}"),
        false => format!("{endpoint}#{config}"),
    }
}
