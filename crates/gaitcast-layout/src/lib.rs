//! The one owner of gaitcast's on-disk layout and of how files are committed.
//!
//! - [`RegistryLayout`]: every folder and file of a registry root (`runs/`, `claims/`,
//!   `queue/`, `experiments/`, `suit-evals/`, `suits/<device>/`, the catalog file, the
//!   deployment log). No other crate joins registry path segments by hand.
//! - [`SuitLayout`]: every folder and file of a suit's state folder (installed models, the
//!   staging area, the `current.json` pointer).
//! - [`fs`]: the one way a file or a folder is published: written under a temporary name,
//!   fsynced (file and folder), then renamed into place, so a reader or a power cut sees the old
//!   state or the new one, never half of either.
//! - [`time`]: RFC 3339 timestamps without a date crate.
//!
//! This crate links nothing but `std` and `thiserror`, so the suit side can use it without the
//! registry's database.

pub mod fs;
mod paths;
pub mod time;

pub use fs::{LayoutError, Result};
pub use paths::{
    DEVICE_NAME_RULE, RegistryLayout, SuitLayout, declarations_beside, is_device_name, is_safe_name,
};
pub use time::now_rfc3339;
