//! The lab side: publish a bundle to a suit and wait for its answer; serve the current bundles
//! to suits that join later; ask suits for their status.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use zenoh::Wait;
use zenoh::query::Queryable;

use crate::bundle::Bundle;
use crate::error::{BridgeError, Result};
use crate::net::{ALL_STATUS, Ack, NetConfig, SuitKeys, SuitStatus};

/// How often a publication is repeated until the suit answers: a suit whose subscription has
/// not reached this session yet gets the next copy (suits answer a repeat of the bundle they
/// serve without verifying it again).
pub const REPUT_EVERY: Duration = Duration::from_millis(500);

/// What became of a publication.
#[derive(Clone, Debug, PartialEq)]
pub enum PublishOutcome {
    /// The suit verified the bundle and serves it (or already served it).
    Accepted(Ack),
    /// The suit refused it and keeps its model; the ack says why.
    Rejected(Ack),
    /// No answer within the timeout.
    Timeout,
}

impl PublishOutcome {
    /// `accepted`, `rejected` or `timeout`: what the registry records.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Accepted(_) => "accepted",
            Self::Rejected(_) => "rejected",
            Self::Timeout => "timeout",
        }
    }

    pub fn ack(&self) -> Option<&Ack> {
        match self {
            Self::Accepted(a) | Self::Rejected(a) => Some(a),
            Self::Timeout => None,
        }
    }
}

/// A lab session.
pub struct Lab {
    session: zenoh::Session,
}

impl Lab {
    pub fn open(net: &NetConfig) -> Result<Self> {
        Ok(Self {
            session: net.open()?,
        })
    }

    pub fn session(&self) -> &zenoh::Session {
        &self.session
    }

    /// Publishes `bundle` to the suit and waits up to `timeout` for its ack. While it waits,
    /// it also answers the suit's model queries with this bundle (a suit that starts now gets
    /// it on joining).
    pub fn publish(
        &self,
        keys: &SuitKeys,
        bundle: &Bundle,
        timeout: Duration,
    ) -> Result<PublishOutcome> {
        self.publish_bytes(keys, &bundle.bytes, &bundle.sha256, timeout)
    }

    /// [`publish`](Self::publish) of raw bytes (tests send damaged bundles this way).
    pub fn publish_bytes(
        &self,
        keys: &SuitKeys,
        bytes: &[u8],
        sha256: &str,
        timeout: Duration,
    ) -> Result<PublishOutcome> {
        let acks = self
            .session
            .declare_subscriber(keys.ack())
            .wait()
            .map_err(BridgeError::zenoh(format!("subscribe to {}", keys.ack())))?;
        let _serving = self.serve_one(keys, bytes.to_vec())?;
        let deadline = Instant::now() + timeout;
        let mut next_put = Instant::now();
        loop {
            let now = Instant::now();
            if now >= deadline {
                return Ok(PublishOutcome::Timeout);
            }
            if now >= next_put {
                self.session
                    .put(keys.model(), bytes.to_vec())
                    .wait()
                    .map_err(BridgeError::zenoh(format!("put {}", keys.model())))?;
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

    /// The status of every suit that answers within `timeout`, by device.
    pub fn suit_status(&self, timeout: Duration) -> Result<Vec<SuitStatus>> {
        let replies = self
            .session
            .get(ALL_STATUS)
            .timeout(timeout)
            .wait()
            .map_err(BridgeError::zenoh(format!("query {ALL_STATUS}")))?;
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
        Ok(out)
    }
}
