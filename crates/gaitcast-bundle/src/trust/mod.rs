//! The lab's root of trust: which keys may sign what, how many of them must, and which suits
//! belong to the lab — after TUF's root role, with its rules for rotation and recovery.
//!
//! Three documents, each a [`SignedDoc`] (the document's JSON *text* and signatures over its
//! exact bytes, so that what is verified is what was signed, whatever JSON library reads it):
//!
//! - a **root** ([`Root`], `gaitcast-root`): the public keys, three roles — `root` (signs
//!   roots), `publish` (signs bundles), `timestamp` (signs freshness statements) — each a set
//!   of key ids and a threshold k (k valid signatures of distinct keys of the role are
//!   needed), the suits of the lab with their ack keys, a version and an expiry (withdrawn TLS
//!   certificates are the CA's own signed list, [`crate::crl`]). The root keys are meant to stay offline.
//! - a **timestamp** ([`Timestamp`], `gaitcast-timestamp`): the lab's statement of the newest
//!   bundle per device (its sequence and model), with a counter one higher at every renewal,
//!   signed by the timestamp role. A suit that has not seen a valid one for longer than its
//!   window (on its monotonic clock) reports itself stale, and refuses a bundle older than the
//!   newest one announced.
//! - the **trust material** a bundle or a `trust` message carries ([`TrustMaterial`]): the
//!   chain of roots (oldest first) and the newest timestamp.
//!
//! A suit is enrolled with a root (its first, trusted as installed, must be signed by a
//! threshold of its own root role: [`TrustedRoot::first`]). It accepts a new root only at
//! the next version and only when a threshold of the *old* root keys and a threshold of the
//! *new* root keys signed it ([`TrustedRoot::update`], TUF §5.3.4–5.3.5), and only when the
//! new root still lists the suit. When an update changes the keys of the publish role, the
//! suit forgets the bundle sequence floor it had (TUF §5.3.11: rotating a role's keys is the
//! recovery from a fast-forward attack), and when it changes the timestamp role, the
//! timestamp counter floor.
//!
//! The module knows no network and no files but through its callers; the suit node
//! (`gaitcast-bridge`) keeps the trusted root and the last timestamp in its state folder, the
//! lab (`gaitcast-lab`) keeps the chain in the registry.

mod author;
mod docs;
#[cfg(test)]
mod tests;
mod verify;

pub use author::{DEFAULT_ROOT_VALID_FOR_S, RoleKeys};
pub use docs::{
    Announced, DocSignature, ROOT_TYPE, Role, RoleName, Roles, Root, SPEC_VERSION, SignedDoc,
    TIMESTAMP_TYPE, Timestamp, TrustMaterial, sign_doc,
};
pub use verify::{TrustRejection, TrustedRoot, role_fingerprint};
