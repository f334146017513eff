//! The suit's root of trust: the root it trusts, the last timestamp statement it accepted and
//! when (on its monotonic clock), and what a new root or statement changes.
//!
//! A node started with a root ([`NodeConfig::root`](super::NodeConfig::root)) is in *root
//! mode*: bundles must be signed by a threshold of the root's publish role, roots and
//! timestamps arrive inside bundles' headers or alone on the suit's `trust` key, and the node
//! is *stale* when no valid timestamp has arrived for longer than its window (counted from its
//! start until the first one). A node without a root trusts its configured keys, as before the
//! root existed, and is never stale.
//!
//! Persisted in the state folder: `root.json` (the trusted root, replaced atomically after
//! every accepted update) and `timestamp.json` (the last accepted statement, whose counter is
//! the floor for the next). The monotonic time of the last statement is not persisted: a
//! restarted suit counts its window from its start.

use std::sync::Mutex;
use std::time::{Duration, Instant};

use gaitcast_bundle::trust::role_fingerprint;
use gaitcast_bundle::trust::{RoleName, SignedDoc, TrustMaterial, TrustRejection, TrustedRoot};
use gaitcast_layout::SuitLayout;

use crate::bundle::{self, Policy};

/// The root, the timestamp floor and the freshness clock of a node in root mode.
#[derive(Debug)]
pub(super) struct TrustState {
    pub root: TrustedRoot,
    /// The counter of the last accepted timestamp (the next must be above).
    pub last_counter: Option<u64>,
    /// The newest sequence the last accepted timestamp announced for this device.
    pub announced: Option<u64>,
    /// When the last valid timestamp arrived, or the node started (monotonic).
    pub fresh_since: Instant,
    pub window: Option<Duration>,
    /// With TLS: the lab CA's certificate, which must have signed a revocation list the suit
    /// keeps, and when the list it keeps was made.
    pub ca: Option<std::path::PathBuf>,
    pub crl_made: Option<i64>,
}

/// What applying trust material changed.
#[derive(Debug, Default, PartialEq, Eq)]
pub(super) struct Applied {
    /// Roots accepted.
    pub roots: usize,
    /// A timestamp accepted.
    pub timestamp: bool,
    /// The publish role's keys changed: the bundle sequence floor is forgotten.
    pub publish_rotated: bool,
    /// A newer revocation list, signed by the CA, was kept.
    pub crl: bool,
}

/// The node's trust: `None` without a root.
#[derive(Debug, Default)]
pub(super) struct Trust {
    pub state: Mutex<Option<TrustState>>,
}

impl Trust {
    /// The trust of a node started with `installed` (the `--root` document), resumed from the
    /// state folder's root when that is newer (and its last timestamp's counter); what could not
    /// be taken back goes to `warnings`.
    pub fn start(
        installed: Option<&SignedDoc>,
        window: Option<Duration>,
        layout: &SuitLayout,
        device: &str,
        ca: Option<&std::path::Path>,
        warnings: &mut Vec<String>,
    ) -> Result<Self, TrustRejection> {
        let Some(installed) = installed else {
            return Ok(Self::default());
        };
        let mut root = TrustedRoot::first(installed.clone())?;
        if let Ok(bytes) = std::fs::read(layout.root_doc()) {
            match SignedDoc::from_json(&bytes)
                .map_err(|message| TrustRejection::Malformed {
                    what: "root",
                    message,
                })
                .and_then(TrustedRoot::first)
            {
                Ok(kept) if kept.version() > root.version() => root = kept,
                Ok(_) => {}
                Err(e) => warnings.push(format!(
                    "suit: {} is not a valid root ({e}); starting from the installed root v{}",
                    layout.root_doc().display(),
                    root.version()
                )),
            }
        }
        let mut state = TrustState {
            root,
            last_counter: None,
            announced: None,
            fresh_since: Instant::now(),
            window,
            ca: ca.map(std::path::Path::to_path_buf),
            crl_made: None,
        };
        if let Some(ca) = ca {
            state.crl_made = std::fs::read(layout.crl())
                .ok()
                .and_then(|pem| gaitcast_bundle::crl::check_crl(&pem, ca).ok())
                .map(|c| c.this_update_unix);
        }
        if let Some(doc) = std::fs::read(layout.timestamp_doc())
            .ok()
            .and_then(|b| SignedDoc::from_json(&b).ok())
            && let Ok(statement) = state.root.check_timestamp(&doc, None)
        {
            state.last_counter = Some(statement.counter);
            state.announced = statement.devices.get(device).map(|a| a.sequence);
        }
        Ok(Self {
            state: Mutex::new(Some(state)),
        })
    }

    pub fn in_root_mode(&self) -> bool {
        self.state.lock().is_ok_and(|s| s.is_some())
    }

    /// The policy bundles are checked against now: in root mode, `base` with the root's
    /// publish role as its trust.
    pub fn policy(&self, base: &Policy) -> Policy {
        let Ok(state) = self.state.lock() else {
            return base.clone();
        };
        match state.as_ref() {
            Some(s) => Policy {
                trust: s.root.publish_store(),
                ..base.clone()
            },
            None => base.clone(),
        }
    }

    /// The newest sequence announced for the device (`None`: none, or no root).
    pub fn announced(&self) -> Option<u64> {
        self.state.lock().ok()?.as_ref()?.announced
    }

    pub fn root_version(&self) -> Option<u64> {
        Some(self.state.lock().ok()?.as_ref()?.root.version())
    }

    /// No valid timestamp for longer than the window.
    pub fn stale(&self) -> bool {
        self.state.lock().is_ok_and(|s| {
            s.as_ref()
                .is_some_and(|s| s.window.is_some_and(|w| s.fresh_since.elapsed() > w))
        })
    }

    /// Applies `material` for `device`: the roots above the trusted version in order (each by
    /// TUF's rule, persisted), then the timestamp (persisted, the clock restarted). A refused
    /// root stops there and is the error; a timestamp whose counter is not new is ignored when
    /// `replays_are_errors` is false (a bundle served again carries the statement of its day).
    /// Without a root nothing happens.
    pub fn apply(
        &self,
        material: &TrustMaterial,
        device: &str,
        layout: &SuitLayout,
        replays_are_errors: bool,
    ) -> Result<Applied, TrustRejection> {
        let Ok(mut guard) = self.state.lock() else {
            return Ok(Applied::default());
        };
        let Some(state) = guard.as_mut() else {
            return Ok(Applied::default());
        };
        let mut applied = Applied::default();
        let (next, count, refused) =
            state
                .root
                .apply_chain(&material.roots, Some(bundle::unix_now()), Some(device));
        if count > 0 {
            let before = &state.root.root.roles;
            applied.publish_rotated = role_fingerprint(before.get(RoleName::Publish))
                != role_fingerprint(next.root.roles.get(RoleName::Publish));
            if role_fingerprint(before.get(RoleName::Timestamp))
                != role_fingerprint(next.root.roles.get(RoleName::Timestamp))
            {
                // TUF §5.3.11: a rotated timestamp role starts its counter afresh.
                state.last_counter = None;
            }
            let _ = gaitcast_layout::fs::write_atomic(&layout.root_doc(), &next.doc.to_json());
            state.root = next;
            applied.roots = count;
        }
        if let Some(e) = refused {
            return Err(e);
        }
        if let (Some(pem), Some(ca)) = (&material.crl, &state.ca)
            && let Ok(checked) = gaitcast_bundle::crl::check_crl(pem.as_bytes(), ca)
            && state
                .crl_made
                .is_none_or(|made| checked.this_update_unix > made)
            && gaitcast_layout::fs::write_atomic(&layout.crl(), pem.as_bytes()).is_ok()
        {
            // A list the CA did not sign, or one not newer, is ignored: the trust material is
            // outside the bundle's signatures.
            state.crl_made = Some(checked.this_update_unix);
            applied.crl = true;
        }
        if let Some(doc) = &material.timestamp {
            match state.root.check_timestamp(doc, state.last_counter) {
                Ok(statement) => {
                    state.last_counter = Some(statement.counter);
                    state.announced = statement.devices.get(device).map(|a| a.sequence);
                    state.fresh_since = Instant::now();
                    let _ =
                        gaitcast_layout::fs::write_atomic(&layout.timestamp_doc(), &doc.to_json());
                    applied.timestamp = true;
                }
                Err(TrustRejection::StaleStatement { .. }) if !replays_are_errors => {}
                Err(e) => return Err(e),
            }
        }
        Ok(applied)
    }
}
