//! The bridge between the lab and its suits, over zenoh.
//!
//! - [`keys`]: the lab's ed25519 signing key and a suit's trusted public keys;
//! - [`bundle`]: a model bundle (weights, config, contract, δ, test input and expected output,
//!   sha256s, signature), how the lab builds it and how a suit verifies it;
//! - [`net`]: zenoh sessions (peer mode, scouting off, explicit endpoints, loopback by
//!   default), the key layout under `gaitcast/suits/<device>/`, and the wire messages;
//! - [`lab`]: publish a bundle and wait for the ack, serve current bundles to late joiners,
//!   ask suits for their status;
//! - [`node`]: the suit runtime's network side: receive, verify and atomically install bundles,
//!   answer acks and status, run the streaming pipeline on replayed or zenoh IMU samples and
//!   publish the step classes.
//!
//! Only this crate knows zenoh and the wire formats; the suit's signal processing lives in
//! `gaitcast-suit`, the registry of deployments in `gaitcast-registry`.

pub mod bundle;
pub mod error;
pub mod keys;
pub mod lab;
pub mod net;
pub mod node;

pub use bundle::{Bundle, BundleSource, Contract, Manifest, Policy, Rejection, Verified};
pub use error::{BridgeError, Result};
pub use keys::{LabKey, TrustStore};
pub use lab::{Lab, PublishOutcome};
pub use net::{Ack, NetConfig, SuitKeys, SuitStatus};
pub use node::{NodeConfig, Pace, RunSummary, SuitNode};
