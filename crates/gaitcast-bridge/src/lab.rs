//! The lab side: publish a bundle to a suit and wait for its answer; serve the current bundles
//! to suits that join later; ask suits for their status.
//!
//! An answer counts only when it is authenticated: signed by the suit's enrolled key over the
//! device, the sha256 and the sequence this lab published ([`crate::ack`]). Any client on the
//! network can put a JSON ack on a suit's `ack` key; one that is unsigned, signed by another
//! key, or bound to another bundle, sequence or device is kept as the reason of an
//! [`PublishOutcome::Unverified`] outcome, and the lab goes on waiting for the suit's own
//! answer until the timeout (so a forged ack cannot hide the real one either).

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use zenoh::Wait;
use zenoh::query::Queryable;

use crate::ack::AckClaim;
use crate::bundle::Bundle;
use crate::error::{BridgeError, Result};
use crate::keys::VerifyingKey;
use crate::net::{ALL_STATUS, Ack, NetConfig, Security, SuitKeys, SuitStatus};
use gaitcast_bundle::TrustMaterial;

/// How often a publication is repeated until the suit answers: a suit whose subscription has
/// not reached this session yet gets the next copy (suits answer a repeat of the bundle they
/// serve without verifying it again).
pub const REPUT_EVERY: Duration = Duration::from_millis(500);

/// How long a status query waits after the first peer appears, for its declarations.
const PEER_SETTLE: Duration = Duration::from_millis(300);

/// What became of a publication.
#[derive(Clone, Debug, PartialEq)]
pub enum PublishOutcome {
    /// The suit verified the bundle and serves it (or already served it).
    Accepted(Ack),
    /// The suit refused it and keeps its model; the ack says why.
    Rejected(Ack),
    /// Only answers that are not authenticated came (unsigned, another key, another bundle,
    /// sequence or device; or no suit key was enrolled): never counted as accepted. The first
    /// such ack and why it does not count.
    Unverified { ack: Ack, why: String },
    /// No answer within the timeout.
    Timeout,
}

impl PublishOutcome {
    /// `accepted`, `rejected`, `unverified-ack` or `timeout`: what the registry records.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Accepted(_) => "accepted",
            Self::Rejected(_) => "rejected",
            Self::Unverified { .. } => UNVERIFIED_ACK,
            Self::Timeout => "timeout",
        }
    }

    pub fn ack(&self) -> Option<&Ack> {
        match self {
            Self::Accepted(a) | Self::Rejected(a) | Self::Unverified { ack: a, .. } => Some(a),
            Self::Timeout => None,
        }
    }
}

/// The outcome word for an answer that is not authenticated.
pub const UNVERIFIED_ACK: &str = "unverified-ack";

/// Why `ack` does not authenticate the suit's answer to the bundle `sha256` with `sequence`
/// for `device`, checked against the enrolled suit key (`None`: none is enrolled).
pub fn check_ack(
    ack: &Ack,
    device: &str,
    sha256: &str,
    sequence: Option<u64>,
    enrolled: Option<&VerifyingKey>,
) -> std::result::Result<(), String> {
    let Some(enrolled) = enrolled else {
        return Err(format!(
            "no suit key is enrolled for {device}, so no ack can be authenticated (enroll the \
             suit's public key: gaitcast keys enroll --suit {device} <suit.pub>)"
        ));
    };
    if ack.device != device {
        return Err(format!(
            "the ack names device {:?}, not {device}",
            ack.device
        ));
    }
    if ack.sequence != sequence {
        let show = |s: Option<u64>| s.map_or_else(|| "none".to_string(), |s| s.to_string());
        return Err(format!(
            "the ack names sequence {}, not the {} published",
            show(ack.sequence),
            show(sequence)
        ));
    }
    let claim = AckClaim {
        device,
        bundle_sha256: sha256,
        sequence,
        accepted: ack.accepted,
        code: &ack.code,
        root_version: ack.root_version,
        stale: ack.stale,
    };
    claim
        .verify(enrolled, ack.key_id.as_deref(), ack.signature.as_deref())
        .map_err(|e| e.to_string())
}

/// What [`Lab::put_until_answered`] repeats: bytes on a key, and what their answer must name.
struct Put<'a> {
    key: String,
    bytes: &'a [u8],
    sha256: &'a str,
    sequence: Option<u64>,
}

/// A lab session.
pub struct Lab {
    session: zenoh::Session,
    warnings: Vec<String>,
}

impl Lab {
    /// A lab session over loopback tcp, without TLS.
    pub fn open(net: &NetConfig) -> Result<Self> {
        Self::open_with(net, &Security::default())
    }

    /// A lab session with `security` (TLS identity, access control, the plain-tcp exception).
    /// What the session deserves a warning for is in [`warnings`](Self::warnings).
    pub fn open_with(net: &NetConfig, security: &Security) -> Result<Self> {
        Ok(Self {
            session: net.open_secure(security, None)?,
            warnings: net.warnings(security),
        })
    }

    /// The warnings of the session's endpoints ([`NetConfig::warnings`]), for the program to
    /// show at every open: each plain tcp endpoint off loopback.
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    pub fn session(&self) -> &zenoh::Session {
        &self.session
    }

    /// Publishes `bundle` to the suit and waits up to `timeout` for its authenticated ack:
    /// signed by `suit_key` (the suit's enrolled public key; `None`: none is enrolled, and no
    /// answer can count) over this bundle's sha256 and sequence ([`check_ack`]). While it
    /// waits, it also answers the suit's model queries with this bundle (a suit that starts
    /// now gets it on joining).
    pub fn publish(
        &self,
        keys: &SuitKeys,
        bundle: &Bundle,
        suit_key: Option<&VerifyingKey>,
        timeout: Duration,
    ) -> Result<PublishOutcome> {
        self.publish_bytes(keys, &bundle.bytes, &bundle.sha256, suit_key, timeout)
    }

    /// [`publish`](Self::publish) of raw bytes (tests send damaged bundles this way). The
    /// sequence the ack must name is the one these bytes' manifest carries, as the suit
    /// reads it ([`bundle::peek`](crate::bundle::peek); none for bytes without a readable
    /// manifest).
    pub fn publish_bytes(
        &self,
        keys: &SuitKeys,
        bytes: &[u8],
        sha256: &str,
        suit_key: Option<&VerifyingKey>,
        timeout: Duration,
    ) -> Result<PublishOutcome> {
        let sequence = crate::bundle::peek(bytes).ok().map(|m| m.sequence);
        let _serving = self.serve_one(keys, bytes.to_vec())?;
        let put = Put {
            key: keys.model(),
            bytes,
            sha256,
            sequence,
        };
        self.put_until_answered(keys, &put, suit_key, timeout)
    }

    /// Puts a trust message (roots, a timestamp: JSON [`TrustMaterial`]) on the suit's `trust`
    /// key until the suit answers or `timeout` passes; the answer counts as for a bundle (signed
    /// by the enrolled key over the message's sha256), `accepted` meaning `trust-accepted`.
    pub fn push_trust(
        &self,
        keys: &SuitKeys,
        material: &TrustMaterial,
        suit_key: Option<&VerifyingKey>,
        timeout: Duration,
    ) -> Result<PublishOutcome> {
        let bytes = serde_json::to_vec(material).map_err(|e| BridgeError::Message {
            what: "the trust message".into(),
            message: e.to_string(),
        })?;
        let sha256 = crate::bundle::sha256_hex(&bytes);
        let put = Put {
            key: keys.trust(),
            bytes: &bytes,
            sha256: &sha256,
            sequence: None,
        };
        self.put_until_answered(keys, &put, suit_key, timeout)
    }

    /// Puts `put.bytes` on `put.key` every [`REPUT_EVERY`] until an authenticated answer to
    /// them arrives on the suit's `ack` key, or `timeout`.
    fn put_until_answered(
        &self,
        keys: &SuitKeys,
        put: &Put<'_>,
        suit_key: Option<&VerifyingKey>,
        timeout: Duration,
    ) -> Result<PublishOutcome> {
        let (key, sha256, sequence) = (&put.key, put.sha256, put.sequence);
        let mut unverified = None;
        let acks = self
            .session
            .declare_subscriber(keys.ack())
            .wait()
            .map_err(BridgeError::zenoh(format!("subscribe to {}", keys.ack())))?;
        let deadline = Instant::now() + timeout;
        let mut next_put = Instant::now();
        loop {
            let now = Instant::now();
            if now >= deadline {
                return Ok(match unverified {
                    Some((ack, why)) => PublishOutcome::Unverified { ack, why },
                    None => PublishOutcome::Timeout,
                });
            }
            if now >= next_put {
                self.session
                    .put(key, put.bytes.to_vec())
                    .wait()
                    .map_err(BridgeError::zenoh(format!("put {key}")))?;
                next_put = now + REPUT_EVERY;
            }
            let wait = deadline
                .min(next_put)
                .saturating_duration_since(Instant::now());
            let sample = acks
                .recv_timeout(wait)
                .map_err(BridgeError::zenoh(format!("receive on {}", keys.ack())))?;
            let Some(sample) = sample else { continue };
            let Ok(ack) = serde_json::from_slice::<Ack>(&sample.payload().to_bytes()) else {
                continue;
            };
            if ack.bundle_sha256 != sha256 {
                continue; // an answer to another publication
            }
            if let Err(why) = check_ack(&ack, keys.device(), sha256, sequence, suit_key) {
                if suit_key.is_none() {
                    // Nothing could ever authenticate an answer: the first one is the outcome.
                    return Ok(PublishOutcome::Unverified { ack, why });
                }
                // Kept (the first one) and said if nothing better comes; keep waiting.
                unverified.get_or_insert((ack, why));
                continue;
            }
            return Ok(if ack.accepted {
                PublishOutcome::Accepted(ack)
            } else {
                PublishOutcome::Rejected(ack)
            });
        }
    }

    /// Puts `bytes` on the suit's model key once, waiting for room on the link rather than
    /// dropping them (zenoh's `Block` congestion control), and waits for no answer: what any
    /// client on the network can do, and how the tests flood a suit.
    pub fn put_model(&self, keys: &SuitKeys, bytes: Vec<u8>) -> Result<()> {
        self.session
            .put(keys.model(), bytes)
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .wait()
            .map_err(BridgeError::zenoh(format!("put {}", keys.model())))
    }

    /// Puts `bytes` on any key once: what any client on the network can do (the tests put
    /// hand-written acks this way, as an attacker would).
    pub fn put_raw(&self, key: &str, bytes: Vec<u8>) -> Result<()> {
        self.session
            .put(key, bytes)
            .wait()
            .map_err(BridgeError::zenoh(format!("put {key}")))
    }

    /// The next payload put on `key` within `timeout` (`None`: nothing came): how a client
    /// that is not the suit sees a publication.
    pub fn receive_one(&self, key: &str, timeout: Duration) -> Result<Option<Vec<u8>>> {
        let sub = self
            .session
            .declare_subscriber(key)
            .wait()
            .map_err(BridgeError::zenoh(format!("subscribe to {key}")))?;
        let sample = sub
            .recv_timeout(timeout)
            .map_err(BridgeError::zenoh(format!("receive on {key}")))?;
        Ok(sample.map(|s| s.payload().to_bytes().into_owned()))
    }

    /// Answers queries on the suit's model key with `bytes` until the returned handle drops.
    pub fn serve_one(&self, keys: &SuitKeys, bytes: Vec<u8>) -> Result<Queryable<()>> {
        let key = keys.model();
        let reply_key = key.clone();
        self.session
            .declare_queryable(&key)
            .callback(move |query| {
                // A failed reply only means the asker went away.
                let _ = query.reply(&reply_key, bytes.clone()).wait();
            })
            .wait()
            .map_err(BridgeError::zenoh(format!("declare the queryable {key}")))
    }

    /// Serves each suit's current bundle (device → bundle bytes) until the handles drop.
    pub fn serve(&self, current: BTreeMap<String, Vec<u8>>) -> Result<Vec<Queryable<()>>> {
        current
            .into_iter()
            .map(|(device, bytes)| self.serve_one(&SuitKeys::new(&device)?, bytes))
            .collect()
    }

    /// The status of every suit that answers within `timeout`, by device, as received
    /// (signed or not; see [`suit_status_verified`](Self::suit_status_verified)).
    pub fn suit_status(&self, timeout: Duration) -> Result<Vec<SuitStatus>> {
        Ok(self.query_status(timeout)?.1)
    }

    /// The status of every suit that answers within `timeout`, each with whether it is
    /// authenticated ([`check_status`]: signed by the suit key `enrolled` returns for its
    /// device, over this query's fresh nonce) or why not.
    pub fn suit_status_verified(
        &self,
        timeout: Duration,
        enrolled: &dyn Fn(&str) -> Option<VerifyingKey>,
    ) -> Result<Vec<(SuitStatus, std::result::Result<(), String>)>> {
        let (nonce, statuses) = self.query_status(timeout)?;
        Ok(statuses
            .into_iter()
            .map(|status| {
                let key = enrolled(&status.device);
                let check = check_status(&status, &nonce, key.as_ref());
                (status, check)
            })
            .collect())
    }

    /// Asks every suit's status key with a fresh random nonce (`?nonce=<32 hex digits>`). A
    /// session that listens for suits that connect to it waits first (up to half the timeout)
    /// for a peer, and a moment more for its declarations: a query reaches only the queryables
    /// known when it leaves.
    fn query_status(&self, timeout: Duration) -> Result<(String, Vec<SuitStatus>)> {
        let started = Instant::now();
        let has_peer = || self.session.info().peers_zid().wait().next().is_some();
        if !has_peer() {
            while !has_peer() && started.elapsed() < timeout / 2 {
                std::thread::sleep(Duration::from_millis(50));
            }
            std::thread::sleep(PEER_SETTLE.min(timeout.saturating_sub(started.elapsed())));
        }
        let timeout = timeout
            .saturating_sub(started.elapsed())
            .max(Duration::from_millis(100));
        let nonce = fresh_nonce();
        let selector = format!("{ALL_STATUS}?nonce={nonce}");
        let replies = self
            .session
            .get(selector.as_str())
            .timeout(timeout)
            .wait()
            .map_err(BridgeError::zenoh(format!("query {selector}")))?;
        let mut out = Vec::new();
        while let Ok(reply) = replies.recv() {
            if let Ok(sample) = reply.result()
                && let Ok(status) =
                    serde_json::from_slice::<SuitStatus>(&sample.payload().to_bytes())
            {
                out.push(status);
            }
        }
        out.sort_by(|a, b| a.device.cmp(&b.device));
        Ok((nonce, out))
    }
}

/// 16 random bytes from the operating system's randomness (rand's thread RNG), hex.
fn fresh_nonce() -> String {
    hex::encode(rand::random::<[u8; 16]>())
}

/// Why `status` does not authenticate as the answer of its suit to the query with `nonce`,
/// checked against the enrolled suit key (`None`: none is enrolled).
pub fn check_status(
    status: &SuitStatus,
    nonce: &str,
    enrolled: Option<&VerifyingKey>,
) -> std::result::Result<(), String> {
    let Some(enrolled) = enrolled else {
        return Err(format!(
            "no suit key is enrolled for {}, so its status cannot be authenticated",
            status.device
        ));
    };
    if status.nonce.as_deref() != Some(nonce) {
        return Err(format!(
            "the status answers another query (nonce {}, not this query's): a replay, or a \
             suit that does not sign its status",
            status.nonce.as_deref().unwrap_or("none")
        ));
    }
    status
        .claim()
        .verify(
            enrolled,
            status.key_id.as_deref(),
            status.signature.as_deref(),
        )
        .map_err(|e| e.for_status())
}
