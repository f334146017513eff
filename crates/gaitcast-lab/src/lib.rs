//! The lab's workflows over the registry and the bridge, as the `gaitcast` commands run them
//! (the CLI parses and prints; everything it does in between is here):
//!
//! - [`suits`]: a suit's enrolled public key ([`suits::enroll`], [`suits::enrolled_key`]), the
//!   suits enrolled, the bundles last accepted by each (served to late joiners);
//! - [`publish`]: build a bundle for one suit with the registry's next sequence number, publish
//!   it, wait for the ack, record the deployment (log first, then the catalog), keep the bytes
//!   the suit accepted ([`publish::publish`]); the same for a rollback;
//! - [`trust`]: the root of trust — the chain of roots, each role's keys, rotation, revocation,
//!   enrolling and withdrawing suits, the timestamp statements ([`trust::init`],
//!   [`trust::update_root`], [`trust::issue_timestamp`]).
//!
//! Progress and warnings go to a caller's sink ([`publish::Event`]); nothing here prints.

pub mod error;
pub mod publish;
pub mod suits;
pub mod trust;

pub use error::{LabError, Result};
