//! Writing roots and timestamps: what the lab does (with its files in `gaitcast-lab`), as pure
//! functions over the documents, so that tests and the lab make them the same way.

use std::collections::BTreeMap;

use super::docs::{
    Announced, ROOT_TYPE, Role, RoleName, Roles, Root, SPEC_VERSION, TIMESTAMP_TYPE, Timestamp,
};
use crate::keys::VerifyingKey;

/// How long a root is valid by default: a year.
pub const DEFAULT_ROOT_VALID_FOR_S: u64 = 365 * 24 * 3600;

/// Keys and threshold of one role, for [`Root::first_version`].
#[derive(Clone, Debug)]
pub struct RoleKeys {
    pub keys: Vec<VerifyingKey>,
    pub threshold: u32,
}

impl Root {
    /// Version 1: the three roles, no suits yet, valid until `expires_at_unix`.
    pub fn first_version(
        root: &RoleKeys,
        publish: &RoleKeys,
        timestamp: &RoleKeys,
        expires_at_unix: u64,
    ) -> Self {
        let empty = || Role {
            key_ids: Vec::new(),
            threshold: 1,
        };
        let mut r = Self {
            kind: ROOT_TYPE.into(),
            spec_version: SPEC_VERSION,
            version: 1,
            expires_at_unix,
            keys: BTreeMap::new(),
            roles: Roles {
                root: empty(),
                publish: empty(),
                timestamp: empty(),
            },
            suits: BTreeMap::new(),
        };
        for (name, keys) in [
            (RoleName::Root, root),
            (RoleName::Publish, publish),
            (RoleName::Timestamp, timestamp),
        ] {
            r.set_role(name, &keys.keys, keys.threshold);
        }
        r
    }

    /// The same root one version later, valid until `expires_at_unix`: what every change
    /// starts from.
    pub fn next_version(&self, expires_at_unix: u64) -> Self {
        Self {
            version: self.version + 1,
            expires_at_unix,
            ..self.clone()
        }
    }

    /// Gives `role` exactly `keys` with `threshold` (a rotation), dropping keys no role names.
    pub fn set_role(&mut self, role: RoleName, keys: &[VerifyingKey], threshold: u32) {
        let ids = keys.iter().map(|k| self.add_key(k)).collect();
        *self.roles.get_mut(role) = Role {
            key_ids: ids,
            threshold,
        };
        self.prune_keys();
    }

    /// Removes the key `id` from every role (a revocation); the roles it was in, by name.
    pub fn remove_key(&mut self, id: &str) -> Vec<RoleName> {
        let mut from = Vec::new();
        for name in RoleName::ALL {
            let role = self.roles.get_mut(name);
            let before = role.key_ids.len();
            role.key_ids.retain(|k| k != id);
            if role.key_ids.len() != before {
                from.push(name);
            }
        }
        self.prune_keys();
        from
    }

    /// Lists `device` with its ack key (enrollment).
    pub fn enroll_suit(&mut self, device: &str, key: &VerifyingKey) {
        self.suits
            .insert(device.to_string(), hex::encode(key.as_bytes()));
    }

    /// Stops listing `device` (its withdrawal); whether it was listed.
    pub fn withdraw_suit(&mut self, device: &str) -> bool {
        self.suits.remove(device).is_some()
    }
}

impl Timestamp {
    /// The statement number `counter` under root `root_version`, announcing `devices`.
    pub fn new(
        root_version: u64,
        counter: u64,
        devices: BTreeMap<String, Announced>,
        issued_at: String,
    ) -> Self {
        Self {
            kind: TIMESTAMP_TYPE.into(),
            spec_version: SPEC_VERSION,
            root_version,
            counter,
            issued_at,
            devices,
        }
    }
}
