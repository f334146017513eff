//! The registry's identities as validated newtypes: [`RunId`], [`ModelId`], [`ExperimentName`]
//! and [`DeviceName`] (the layout's, re-exported).
//!
//! Each of them becomes a path segment under the registry root (`runs/<run-id>/`,
//! `experiments/<name>.yaml`, `suits/<device>/`), so each is checked once, when it is made, with
//! [`gaitcast_layout::is_safe_name`]: ASCII letters, digits, `-`, `_` and `.`, not starting with
//! a dot, at most 128 bytes. Past construction a value is known to be safe to join to a path and
//! to bind as a SQL parameter; none is ever spliced into SQL text.
//!
//! Every id derefs to `str`, so a `&RunId` goes wherever a `&str` is read.

use std::fmt;
use std::ops::Deref;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::error::{RegistryError, Result};

macro_rules! name_type {
    ($(#[$doc:meta])* $name:ident, $what:literal) => {
        $(#[$doc])*
        #[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
        #[serde(try_from = "String", into = "String")]
        pub struct $name(String);

        impl $name {
            /// What this kind of name is called in messages.
            pub const WHAT: &'static str = $what;

            /// Checks `value` and wraps it; fails with [`RegistryError::InvalidId`] naming the
            /// value and why.
            pub fn new(value: impl Into<String>) -> Result<Self> {
                let value = value.into();
                check(Self::WHAT, &value)?;
                Ok(Self(value))
            }

            /// The name as text.
            pub fn as_str(&self) -> &str {
                &self.0
            }
        }

        impl Deref for $name {
            type Target = str;
            fn deref(&self) -> &str {
                &self.0
            }
        }

        impl AsRef<str> for $name {
            fn as_ref(&self) -> &str {
                &self.0
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(&self.0)
            }
        }

        impl FromStr for $name {
            type Err = RegistryError;
            fn from_str(value: &str) -> Result<Self> {
                Self::new(value)
            }
        }

        impl TryFrom<String> for $name {
            type Error = RegistryError;
            fn try_from(value: String) -> Result<Self> {
                Self::new(value)
            }
        }

        impl TryFrom<&str> for $name {
            type Error = RegistryError;
            fn try_from(value: &str) -> Result<Self> {
                Self::new(value)
            }
        }

        impl TryFrom<&String> for $name {
            type Error = RegistryError;
            fn try_from(value: &String) -> Result<Self> {
                Self::new(value.as_str())
            }
        }

        impl From<&$name> for $name {
            fn from(value: &$name) -> Self {
                value.clone()
            }
        }

        impl From<$name> for String {
            fn from(value: $name) -> String {
                value.0
            }
        }

        impl PartialEq<str> for $name {
            fn eq(&self, other: &str) -> bool {
                self.0 == other
            }
        }

        impl PartialEq<&str> for $name {
            fn eq(&self, other: &&str) -> bool {
                self.0 == *other
            }
        }

        impl duckdb::ToSql for $name {
            fn to_sql(&self) -> duckdb::Result<duckdb::types::ToSqlOutput<'_>> {
                self.0.to_sql()
            }
        }
    };
}

name_type!(
    /// A run's content id (the folder name under `runs/`).
    RunId,
    "run id"
);
name_type!(
    /// A trained model's id: the id of the run that trained it (`models.model_id`).
    ModelId,
    "model id"
);
name_type!(
    /// An experiment's name (its spec copy is `experiments/<name>.yaml`).
    ExperimentName,
    "experiment name"
);
/// A suit's device name (its lab state is `suits/<device>/`): the layout's one type, which
/// keys, TLS and the bridge take too.
pub use gaitcast_layout::DeviceName;

impl From<gaitcast_layout::InvalidDeviceName> for RegistryError {
    fn from(e: gaitcast_layout::InvalidDeviceName) -> Self {
        RegistryError::InvalidId {
            what: DeviceName::WHAT,
            value: e.value,
            reason: gaitcast_layout::DEVICE_NAME_RULE,
        }
    }
}

impl From<RunId> for ModelId {
    /// A model's id is the id of the run that trained it.
    fn from(run: RunId) -> Self {
        Self(run.0)
    }
}

impl ModelId {
    /// The run that trained this model (the same id).
    pub fn run_id(&self) -> RunId {
        RunId(self.0.clone())
    }
}

/// Anything a look-up takes as an id: the id itself, a reference to one, or text (checked on
/// the way in, so a bad name fails with [`RegistryError::InvalidId`] before any SQL runs).
pub trait IdArg<T> {
    /// The validated id.
    fn into_id(self) -> Result<T>;
}

impl<T, U> IdArg<T> for U
where
    U: TryInto<T>,
    RegistryError: From<U::Error>,
{
    fn into_id(self) -> Result<T> {
        self.try_into().map_err(RegistryError::from)
    }
}

fn check(what: &'static str, value: &str) -> Result<()> {
    if gaitcast_layout::is_safe_name(value) {
        return Ok(());
    }
    let reason = if value.is_empty() {
        "it is empty"
    } else if value.starts_with('.') {
        "it starts with a dot"
    } else if value.len() > 128 {
        "it is longer than 128 bytes"
    } else {
        "use ASCII letters, digits, '-', '_' or '.'"
    };
    Err(RegistryError::InvalidId {
        what,
        value: value.to_owned(),
        reason,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_that_are_path_segments_pass() {
        for good in ["paper-loso", "3f2a9c", "suit_7", "v1.2"] {
            assert_eq!(ExperimentName::new(good).expect(good).as_str(), good);
            assert!(RunId::new(good).is_ok());
        }
    }

    #[test]
    fn a_device_name_takes_the_one_device_rule() {
        // `suit.01` is a safe path segment but not a zenoh key segment or a device name.
        for bad in ["suit.01", "a*", &"x".repeat(65)] {
            let error = DeviceName::new(bad).expect_err(bad).to_string();
            assert!(error.contains(gaitcast_layout::DEVICE_NAME_RULE), "{error}");
        }
        assert!(ExperimentName::new("suit.01").is_ok());
        assert!(DeviceName::new("suit-01_a").is_ok());
    }

    #[test]
    fn names_that_would_escape_or_hide_are_refused() {
        for bad in ["", ".hidden", "a/b", "a\\b", "x y", "../up", "é"] {
            let error = DeviceName::new(bad).expect_err(bad);
            let text = error.to_string();
            assert!(text.contains("device name"), "{text}");
            assert!(text.contains(&format!("{bad:?}")), "{text}");
        }
    }

    #[test]
    fn ids_bind_and_round_trip_through_serde() {
        let id = ModelId::new("abc123").expect("id");
        let json = serde_json::to_string(&id).expect("json");
        assert_eq!(json, "\"abc123\"");
        let back: ModelId = serde_json::from_str(&json).expect("back");
        assert_eq!(back, id);
        assert!(serde_json::from_str::<ModelId>("\"a/b\"").is_err());
        assert_eq!(id.run_id().as_str(), "abc123");
    }
}
