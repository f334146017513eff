//! Model bundles and the keys that sign them: everything a suit needs to decide whether a model
//! may run, and nothing that moves bytes.
//!
//! - [`keys`]: the lab's ed25519 signing key ([`LabKey`]) and a suit's trusted public keys
//!   ([`TrustStore`]), both as small text files;
//! - [`bundle`]: the bundle format (magic, signed JSON manifest, config, weights), how the lab
//!   [`build`](bundle::build)s one from a model folder and how a suit
//!   [`verify`](bundle::verify)s one (size, framing, trusted key and signature, format
//!   version, target device, expiry and sequence against the suit's [`Freshness`], sha256s,
//!   input contract, loading, the test input through the streaming TCN), each failure a
//!   [`Rejection`] with a stable code;
//! - [`ack`]: what a suit's ack signature covers ([`AckClaim`]: device, bundle sha256,
//!   sequence, answer) and how the lab checks it against the enrolled suit key;
//! - [`trust`]: the root of trust (after TUF): the root document with its roles (root,
//!   publish, timestamp), thresholds and suits, the root chain a suit accepts, and the
//!   timestamp statements that tell a suit it is up to date;
//! - [`tls`]: the lab's TLS certificate authority and the certificates it signs for the lab
//!   and each suit (rcgen), which zenoh's TLS transport uses for mutual authentication;
//! - [`crl`]: the CA's signed list of withdrawn TLS certificates, which every TLS session
//!   checks at each handshake;
//! - [`error`]: [`BundleError`], for key files, certificates and building.
//!
//! This crate knows neither zenoh nor DuckDB: the transport is `gaitcast-bridge`'s, the
//! registry of deployments `gaitcast-registry`'s. The module graph: `error` ← `keys` ← `trust`
//! ← `bundle`, `keys` ← `ack`, and `keys` ← `tls`.
//!
//! ```no_run
//! use gaitcast_bundle::bundle::{self, BundleSource, Contract, Freshness, Policy};
//! use gaitcast_bundle::{LabKey, TrustStore};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let key = LabKey::read("keys/lab.key".as_ref())?;
//! let source = BundleSource {
//!     dir: "registry/runs/abc/model".as_ref(),
//!     model_id: "abc",
//!     experiment: "hugadb",
//!     model: "tcn",
//!     delta: -27,
//!     devices: &["suit-01".to_string()],
//!     sequence: 1,
//!     valid_for_s: bundle::DEFAULT_VALID_FOR_S,
//! };
//! let built = bundle::build(&source, &key)?;
//! let policy = Policy {
//!     trust: TrustStore::new(vec![key.public()]),
//!     contract: Contract::default(),
//!     max_bytes: bundle::DEFAULT_MAX_BYTES,
//! };
//! // The suit `suit-01`, which has accepted nothing yet.
//! let freshness = Freshness::now("suit-01", None);
//! let verified = bundle::verify(&built.bytes, &policy, &freshness, "staging".as_ref())?;
//! assert_eq!(verified.manifest.model_id, "abc");
//! # Ok(())
//! # }
//! ```

pub mod ack;
pub mod bundle;
pub mod crl;
pub mod error;
pub mod keys;
pub mod tls;
pub mod trust;

pub use ack::{AckClaim, AckProblem, StatusClaim};
pub use bundle::{
    Bundle, BundleSource, Contract, Freshness, Manifest, Policy, Rejection, Verified,
};
pub use error::{BundleError, Result};
pub use gaitcast_layout::DeviceName;
pub use keys::{LabKey, SuitKey, TrustStore};
pub use tls::TlsIdentity;
pub use trust::{SignedDoc, TrustMaterial, TrustRejection, TrustedRoot};
