//! The node's status: its counters and the model it serves, answered (signed, over the
//! asker's nonce) on the suit's `status` key.

use std::sync::Arc;
use std::sync::atomic::Ordering;

use zenoh::Wait;
use zenoh::query::Queryable;

use super::Shared;
use crate::error::{BridgeError, Result};
use crate::keys::SuitKey;
use crate::net::{SuitKeys, SuitStatus};

/// Answers status queries on the suit's `status` key: the counters now, with the query's
/// `nonce` parameter (short hex only), signed by `identity` when the node has its key.
pub(super) fn declare(
    session: &zenoh::Session,
    keys: &SuitKeys,
    shared: &Arc<Shared>,
    identity: Option<SuitKey>,
) -> Result<Queryable<()>> {
    let (shared, device, key) = (shared.clone(), keys.device().to_string(), keys.status());
    session
        .declare_queryable(keys.status())
        .callback(move |query| {
            let mut status = status_of(&shared, &device);
            // The asker's nonce goes into the signed claim, so an answer captured earlier does
            // not pass for a fresh one; only short hex is echoed.
            status.nonce = query
                .parameters()
                .get("nonce")
                .filter(|n| {
                    n.len() <= crate::net::MAX_NONCE_LEN && n.chars().all(|c| c.is_ascii_hexdigit())
                })
                .map(str::to_string);
            if let Some(identity) = &identity {
                status.sign(identity);
            }
            if let Ok(json) = serde_json::to_vec(&status) {
                let _ = query.reply(&key, json).wait();
            }
        })
        .wait()
        .map_err(BridgeError::zenoh(format!("declare {}", keys.status())))
}

/// The status now, unsigned and without a nonce.
pub(super) fn status_of(shared: &Shared, device: &str) -> SuitStatus {
    let current = shared.current();
    SuitStatus {
        device: device.to_string(),
        model_id: current.as_ref().map(|i| i.manifest.model_id.clone()),
        bundle_sha256: current.as_ref().map(|i| i.sha256.clone()),
        since: current.as_ref().map(|i| i.since.clone()),
        accepted: shared.accepted.load(Ordering::Relaxed),
        rejected: shared.rejected.load(Ordering::Relaxed),
        samples: shared.samples.load(Ordering::Relaxed),
        highest_sequence: shared.highest(),
        oversized: shared.oversized.load(Ordering::Relaxed),
        dropped: shared.dropped.load(Ordering::Relaxed),
        nonce: None,
        key_id: None,
        signature: None,
        root_version: shared.trust.root_version(),
        announced_sequence: shared.trust.announced(),
        stale: shared.trust.stale(),
    }
}
