//! What the lab keeps per suit under `registry/suits/<device>/`: the suit's enrolled public key
//! (only acks signed by it count as accepted) and the bundle it last accepted.

use std::collections::BTreeMap;
use std::path::Path;

use gaitcast_bridge::DeviceName;
use gaitcast_bridge::keys::{self, VerifyingKey};
use gaitcast_layout::RegistryLayout;

use crate::error::{LabError, Result};

/// What [`enroll`] did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Enrolled {
    /// The same key was enrolled already: nothing changed.
    Already { key_id: String },
    /// The key is now the suit's (replacing `replaced`, when `--replace` allowed it).
    Now {
        key_id: String,
        path: std::path::PathBuf,
        replaced: Option<String>,
    },
}

/// Enrolls the public key at `public` for `device` in the registry at `root`; another key
/// already enrolled is only replaced with `replace`.
pub fn enroll(root: &Path, device: &DeviceName, public: &Path, replace: bool) -> Result<Enrolled> {
    let key = keys::read_public(public)?;
    let layout = RegistryLayout::new(root);
    let path = layout.suit_public_key(device);
    let mut replaced = None;
    if let Ok(old) = keys::read_public(&path) {
        if old == key {
            return Ok(Enrolled::Already {
                key_id: keys::key_id(&key),
            });
        }
        if !replace {
            return Err(LabError::Refused(format!(
                "{}: {device} already has suit key {} enrolled; give --replace to enroll {} \
                 instead",
                path.display(),
                keys::key_id(&old),
                keys::key_id(&key)
            )));
        }
        replaced = Some(keys::key_id(&old));
    }
    gaitcast_layout::fs::create_dir_all(&layout.suit(device))?;
    let text = std::fs::read(public).map_err(|source| LabError::Io {
        path: public.to_path_buf(),
        what: "read the public key",
        source,
    })?;
    gaitcast_layout::fs::write_atomic(&path, &text)?;
    Ok(Enrolled::Now {
        key_id: keys::key_id(&key),
        path,
        replaced,
    })
}

/// The suit key enrolled for `device`, if any (an unreadable one is an error). In root mode
/// the root's list decides: a suit it does not list (withdrawn) has none, whatever
/// `registry/suits/<device>/suit.pub` holds.
pub fn enrolled_key(root: &Path, device: &DeviceName) -> Result<Option<VerifyingKey>> {
    if let Some(trust) = crate::trust::load(root)? {
        return Ok(trust.suit_key(device));
    }
    let path = RegistryLayout::new(root).suit_public_key(device);
    if !path.exists() {
        return Ok(None);
    }
    Ok(Some(keys::read_public(&path)?))
}

/// The enrolled key of a device named by a status message (any text): `None` for a name that
/// is not a device name or has no readable key.
pub fn enrolled_key_of(root: &Path, device: &str) -> Option<VerifyingKey> {
    let device = DeviceName::new(device).ok()?;
    enrolled_key(root, &device).ok().flatten()
}

/// The suits with an enrolled key (`registry/suits/<device>/suit.pub`), by name; in root mode
/// the suits the root lists.
pub fn enrolled_suits(root: &Path) -> Vec<String> {
    if let Ok(Some(trust)) = crate::trust::load(root) {
        return trust.root().suits.keys().cloned().collect();
    }
    let layout = RegistryLayout::new(root);
    let mut out: Vec<String> = suit_folders(&layout)
        .into_iter()
        .filter(|d| layout.suit_public_key(d).exists())
        .map(String::from)
        .collect();
    out.sort();
    out
}

/// The bytes last accepted by each suit (`registry/suits/<device>/current.bundle`), by device:
/// what `gaitcast bridge serve` hands to suits that join later.
pub fn current_bundles(root: &Path) -> BTreeMap<String, Vec<u8>> {
    let layout = RegistryLayout::new(root);
    suit_folders(&layout)
        .into_iter()
        .filter_map(|d| {
            let bytes = std::fs::read(layout.suit_current_bundle(&d)).ok()?;
            Some((d.to_string(), bytes))
        })
        .collect()
}

/// The device folders under `suits/` (names that break the device rule are skipped).
fn suit_folders(layout: &RegistryLayout) -> Vec<DeviceName> {
    std::fs::read_dir(layout.suits())
        .map(|entries| {
            entries
                .flatten()
                .filter_map(|e| e.file_name().to_str().map(str::to_string))
                .filter_map(|d| DeviceName::new(d).ok())
                .collect()
        })
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;
    use gaitcast_bridge::SuitKey;

    #[test]
    fn enroll_keeps_one_key_unless_told_to_replace() {
        let dir = tempfile::tempdir().expect("tempdir");
        let root = dir.path().join("registry");
        let device = DeviceName::new("suit-e").expect("device");
        let (_, first) = SuitKey::from_seed([1; 32])
            .write(&dir.path().join("first"))
            .expect("write");
        let (_, second) = SuitKey::from_seed([2; 32])
            .write(&dir.path().join("second"))
            .expect("write");
        assert!(matches!(
            enroll(&root, &device, &first, false).expect("enrolls"),
            Enrolled::Now { replaced: None, .. }
        ));
        assert!(matches!(
            enroll(&root, &device, &first, false).expect("again"),
            Enrolled::Already { .. }
        ));
        let refused = enroll(&root, &device, &second, false).expect_err("another key");
        assert!(refused.to_string().contains("--replace"), "{refused}");
        assert_eq!(
            enrolled_key(&root, &device).expect("reads"),
            Some(keys::read_public(&first).expect("first"))
        );
        assert!(matches!(
            enroll(&root, &device, &second, true).expect("replaces"),
            Enrolled::Now {
                replaced: Some(_),
                ..
            }
        ));
        assert_eq!(enrolled_suits(&root), vec!["suit-e".to_string()]);
        assert!(enrolled_key_of(&root, "suit.e").is_none());
        assert!(current_bundles(&root).is_empty());
    }
}
