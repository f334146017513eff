//! The one owner of gaitcast's on-disk layout and of how files are committed.
//!
//! - [`RegistryLayout`]: every folder and file of a registry root (`runs/`, `claims/`,
//!   `queue/`, `experiments/`, `suit-evals/`, `suits/<device>/`, the catalog file, the
//!   deployment log). No other crate joins registry path segments by hand.
//! - [`Checkout`]: a checkout's `registry/`, `reports/` and `keys/` ([`KeysLayout`],
//!   [`TlsLayout`]); no other crate joins those folders' names by hand.
//! - [`DeviceName`]: the one device-name type of keys, TLS, bundles, the registry and the bridge.
//! - [`SuitLayout`]: every folder and file of a suit's state folder (installed models, the
//!   staging area, the `current.json` pointer).
//! - [`fs`]: the one way a file or a folder is published: written under a temporary name,
//!   fsynced (file and folder), then renamed into place, so a reader or a power cut sees the old
//!   state or the new one, never half of either.
//! - [`time`]: RFC 3339 timestamps without a date crate.
//!
//! This crate links nothing but `std`, `serde` and `thiserror`, so the suit side can use it without the
//! registry's database.

mod checkout;
mod device;
pub mod fs;
mod paths;
pub mod time;

pub use checkout::{Checkout, KeysLayout, TlsLayout};
pub use device::{DEVICE_NAME_RULE, DeviceName, InvalidDeviceName, is_device_name};
pub use fs::{LayoutError, Result};
pub use paths::{RegistryLayout, SuitLayout, declarations_beside, is_safe_name};
pub use time::now_rfc3339;
