//! Model bundles and the keys that sign them: everything a suit needs to decide whether a model
//! may run, and nothing that moves bytes.
//!
//! - [`keys`]: the lab's ed25519 signing key ([`LabKey`]) and a suit's trusted public keys
//!   ([`TrustStore`]), both as small text files;
//! - [`bundle`]: the bundle format (magic, signed JSON manifest, config, weights), how the lab
//!   [`build`](bundle::build)s one from a model folder and how a suit
//!   [`verify`](bundle::verify)s one (size, framing, trusted key and signature, sha256s, input
//!   contract, loading, the test input through the streaming TCN), each failure a
//!   [`Rejection`] with a stable code;
//! - [`error`]: [`BundleError`], for key files and building.
//!
//! This crate knows neither zenoh nor DuckDB: the transport is `gaitcast-bridge`'s, the
//! registry of deployments `gaitcast-registry`'s. The module graph is a line: `error` ← `keys`
//! ← `bundle`.
//!
//! ```no_run
//! use gaitcast_bundle::bundle::{self, BundleSource, Contract, Policy};
//! use gaitcast_bundle::{LabKey, TrustStore};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let key = LabKey::read("keys/lab.key".as_ref())?;
//! let source = BundleSource {
//!     dir: "registry/runs/abc/model".as_ref(),
//!     model_id: "abc",
//!     experiment: "hugadb",
//!     model: "tcn",
//!     delta: -27,
//! };
//! let built = bundle::build(&source, &key)?;
//! let policy = Policy {
//!     trust: TrustStore::new(vec![key.public()]),
//!     contract: Contract::default(),
//!     max_bytes: bundle::DEFAULT_MAX_BYTES,
//! };
//! let verified = bundle::verify(&built.bytes, &policy, "staging".as_ref())?;
//! assert_eq!(verified.manifest.model_id, "abc");
//! # Ok(())
//! # }
//! ```

pub mod bundle;
pub mod error;
pub mod keys;

pub use bundle::{Bundle, BundleSource, Contract, Manifest, Policy, Rejection, Verified};
pub use error::{BundleError, Result};
pub use keys::{LabKey, TrustStore};
