//! A suit's device name: the one type keys, TLS certificates, bundles, the registry and the
//! bridge take, so a name one of them accepts is a name all of them accept.

use std::fmt;
use std::ops::Deref;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// The one rule for a suit's device name, in words ([`is_device_name`]).
pub const DEVICE_NAME_RULE: &str = "use 1 to 64 ASCII letters, digits, '-' or '_'";

/// True for a valid device name: 1 to 64 ASCII letters, digits, `-` or `_`. A device name is a
/// path segment (`suits/<device>/`), a zenoh key segment (`gaitcast/suits/<device>/…`, where a
/// dot or a wildcard would mean something else) and part of a TLS common name, so every one of
/// those takes exactly this rule.
pub fn is_device_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= 64
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'-' | b'_'))
}

/// A checked device name ([`is_device_name`]); past construction it is safe as a path segment,
/// a zenoh key segment and part of a certificate's common name.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct DeviceName(String);

/// A name that is not a device name: what it was and the rule.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("invalid device name {value:?}: {}", DEVICE_NAME_RULE)]
pub struct InvalidDeviceName {
    /// The refused text.
    pub value: String,
}

impl DeviceName {
    /// What this kind of name is called in messages.
    pub const WHAT: &'static str = "device name";

    /// Checks `value` by the one rule and wraps it.
    pub fn new(value: impl Into<String>) -> Result<Self, InvalidDeviceName> {
        let value = value.into();
        if is_device_name(&value) {
            Ok(Self(value))
        } else {
            Err(InvalidDeviceName { value })
        }
    }

    /// The name as text.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl Deref for DeviceName {
    type Target = str;
    fn deref(&self) -> &str {
        &self.0
    }
}

impl AsRef<str> for DeviceName {
    fn as_ref(&self) -> &str {
        &self.0
    }
}

impl fmt::Display for DeviceName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl FromStr for DeviceName {
    type Err = InvalidDeviceName;
    fn from_str(value: &str) -> Result<Self, InvalidDeviceName> {
        Self::new(value)
    }
}

impl TryFrom<String> for DeviceName {
    type Error = InvalidDeviceName;
    fn try_from(value: String) -> Result<Self, InvalidDeviceName> {
        Self::new(value)
    }
}

impl TryFrom<&str> for DeviceName {
    type Error = InvalidDeviceName;
    fn try_from(value: &str) -> Result<Self, InvalidDeviceName> {
        Self::new(value)
    }
}

impl TryFrom<&String> for DeviceName {
    type Error = InvalidDeviceName;
    fn try_from(value: &String) -> Result<Self, InvalidDeviceName> {
        Self::new(value.as_str())
    }
}

impl From<&DeviceName> for DeviceName {
    fn from(value: &DeviceName) -> Self {
        value.clone()
    }
}

impl From<DeviceName> for String {
    fn from(value: DeviceName) -> String {
        value.0
    }
}

impl PartialEq<str> for DeviceName {
    fn eq(&self, other: &str) -> bool {
        self.0 == other
    }
}

impl PartialEq<&str> for DeviceName {
    fn eq(&self, other: &&str) -> bool {
        self.0 == *other
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_one_rule() {
        for good in ["suit-01", "suit_a", "S1", &"x".repeat(64)] {
            assert!(DeviceName::new(good).is_ok(), "{good}");
        }
        for bad in ["", "suit.01", "a/b", "*", "suit 1", "é", &"x".repeat(65)] {
            let e = DeviceName::new(bad).expect_err(bad);
            assert!(e.to_string().contains(DEVICE_NAME_RULE), "{e}");
            assert!(e.to_string().contains(&format!("{bad:?}")), "{e}");
        }
    }

    #[test]
    fn serde_checks_on_the_way_in() {
        let name = DeviceName::new("suit-7").expect("name");
        let json = serde_json::to_string(&name).expect("json");
        assert_eq!(json, "\"suit-7\"");
        assert_eq!(
            serde_json::from_str::<DeviceName>(&json).expect("back"),
            name
        );
        assert!(serde_json::from_str::<DeviceName>("\"suit.01\"").is_err());
    }
}
