//! The lab's signing keys (ed25519) and a suit's trusted public keys.
//!
//! `gaitcast keys generate --out keys/lab` writes two small text files:
//!
//! ```text
//! keys/lab.key   gaitcast-ed25519-secret v1 / <64 hex digits>   (mode 0600; keep it in the lab)
//! keys/lab.pub   gaitcast-ed25519-public v1 / <64 hex digits>   (copy it to every suit)
//! ```
//!
//! A suit trusts exactly the public keys it is configured with ([`TrustStore`]); a bundle
//! signed by any other key is rejected.
//!
//! Each suit has a key pair of its own in the same format ([`SuitKey`]; `gaitcast keys
//! generate --suit <device>` writes `keys/suits/<device>.key` and `.pub`): the suit signs its
//! acks with the secret half ([`crate::ack`]), the lab enrolls the public half. A key is named by its id, the first 16 hex digits of
//! the sha256 of its 32 public bytes, which is what bundles and error messages quote.

use std::fs;
use std::path::{Path, PathBuf};

pub use ed25519_dalek::VerifyingKey;
use ed25519_dalek::{Signature, Signer, SigningKey};
use rand::RngCore;
use sha2::{Digest, Sha256};

use gaitcast_layout::{DeviceName, KeysLayout};

use crate::error::{BundleError, Result};

const SECRET_TAG: &str = "gaitcast-ed25519-secret v1";
const PUBLIC_TAG: &str = "gaitcast-ed25519-public v1";

/// The id of a public key: the first 16 hex digits of its sha256.
pub fn key_id(key: &VerifyingKey) -> String {
    hex::encode(&Sha256::digest(key.as_bytes())[..8])
}

/// The lab's signing key, or (as [`SuitKey`]) a suit's: an ed25519 secret key in a small text
/// file.
#[derive(Clone)]
pub struct LabKey {
    key: SigningKey,
}

impl std::fmt::Debug for LabKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LabKey")
            .field("id", &self.id())
            .finish_non_exhaustive()
    }
}

/// A suit's own signing key, which signs its acks: the same key type and file format as the
/// lab's.
pub type SuitKey = LabKey;

/// Where `gaitcast keys generate --suit <device>` writes a suit's key pair by default:
/// `keys/suits/<device>` (`.key`, `.pub`).
pub fn default_suit_key_stem(device: &DeviceName) -> PathBuf {
    KeysLayout::relative().suit_stem(device)
}

impl LabKey {
    /// A fresh key from the operating system's random source (through `rand`'s thread RNG,
    /// a CSPRNG seeded from the OS).
    pub fn generate() -> Self {
        let mut seed = [0u8; 32];
        rand::rng().fill_bytes(&mut seed);
        Self::from_seed(seed)
    }

    /// A key from its 32 secret bytes (tests use fixed seeds).
    pub fn from_seed(seed: [u8; 32]) -> Self {
        Self {
            key: SigningKey::from_bytes(&seed),
        }
    }

    pub fn public(&self) -> VerifyingKey {
        self.key.verifying_key()
    }

    pub fn id(&self) -> String {
        key_id(&self.public())
    }

    pub fn sign(&self, message: &[u8]) -> Signature {
        self.key.sign(message)
    }

    /// Writes `<stem>.key` (mode 0600) and `<stem>.pub`; refuses to overwrite an existing key.
    pub fn write(&self, stem: &Path) -> Result<(PathBuf, PathBuf)> {
        let secret = stem.with_extension("key");
        let public = stem.with_extension("pub");
        for path in [&secret, &public] {
            if path.exists() {
                return Err(BundleError::Key {
                    path: path.clone(),
                    message: "already exists; remove it first to replace the key".into(),
                });
            }
        }
        if let Some(dir) = stem.parent().filter(|d| !d.as_os_str().is_empty()) {
            fs::create_dir_all(dir).map_err(BundleError::io(dir, "create the key folder"))?;
        }
        write_private(
            &secret,
            format!("{SECRET_TAG}\n{}\n", hex::encode(self.key.to_bytes())).as_bytes(),
        )?;
        fs::write(
            &public,
            format!("{PUBLIC_TAG}\n{}\n", hex::encode(self.public().as_bytes())),
        )
        .map_err(BundleError::io(&public, "write the public key"))?;
        Ok((secret, public))
    }

    /// Reads a `.key` file.
    pub fn read(path: &Path) -> Result<Self> {
        let bytes = read_tagged(path, SECRET_TAG)?;
        Ok(Self::from_seed(bytes))
    }
}

/// Reads a `.pub` file.
pub fn read_public(path: &Path) -> Result<VerifyingKey> {
    let bytes = read_tagged(path, PUBLIC_TAG)?;
    VerifyingKey::from_bytes(&bytes).map_err(|e| BundleError::Key {
        path: path.to_path_buf(),
        message: format!("not an ed25519 public key: {e}"),
    })
}

/// The public keys a suit accepts bundles from, and how many of them must sign a bundle: 1
/// for a store of trusted keys ([`TrustStore::new`], [`TrustStore::read`]), the publish role's
/// threshold for a root's ([`crate::trust::TrustedRoot::publish_store`]).
#[derive(Clone, Debug, Default)]
pub struct TrustStore {
    keys: Vec<VerifyingKey>,
    threshold: usize,
}

impl TrustStore {
    pub fn new(keys: Vec<VerifyingKey>) -> Self {
        Self { keys, threshold: 1 }
    }

    /// `keys`, of which `threshold` (at least 1) distinct ones must sign.
    pub fn with_threshold(keys: Vec<VerifyingKey>, threshold: usize) -> Self {
        Self {
            keys,
            threshold: threshold.max(1),
        }
    }

    /// How many distinct trusted keys must sign.
    pub fn threshold(&self) -> usize {
        self.threshold.max(1)
    }

    /// Whether `public` is one of the trusted keys.
    pub fn trusts(&self, public: &VerifyingKey) -> bool {
        self.keys.contains(public)
    }

    /// Reads `.pub` files; a folder contributes every `.pub` file in it.
    pub fn read(paths: &[PathBuf]) -> Result<Self> {
        let mut keys = Vec::new();
        for path in paths {
            if path.is_dir() {
                let mut files: Vec<PathBuf> = fs::read_dir(path)
                    .map_err(BundleError::io(path, "list the trusted keys"))?
                    .flatten()
                    .map(|e| e.path())
                    .filter(|p| p.extension().is_some_and(|e| e == "pub"))
                    .collect();
                files.sort();
                for file in files {
                    keys.push(read_public(&file)?);
                }
            } else {
                keys.push(read_public(path)?);
            }
        }
        if keys.is_empty() {
            return Err(BundleError::NoTrustedKey);
        }
        Ok(Self::new(keys))
    }

    pub fn ids(&self) -> Vec<String> {
        self.keys.iter().map(key_id).collect()
    }

    /// Whether `public` is trusted and `signature` is its signature of `message`.
    pub fn check(&self, public: &VerifyingKey, message: &[u8], signature: &Signature) -> Trust {
        if !self.keys.contains(public) {
            return Trust::UnknownKey;
        }
        // Strict verification: rejects weak public keys and non-canonical signatures (the
        // malleable forms plain `verify` accepts).
        match public.verify_strict(message, signature) {
            Ok(()) => Trust::Valid,
            Err(_) => Trust::BadSignature,
        }
    }
}

/// The outcome of [`TrustStore::check`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Trust {
    Valid,
    UnknownKey,
    BadSignature,
}

fn read_tagged(path: &Path, tag: &str) -> Result<[u8; 32]> {
    let bad = |message: String| BundleError::Key {
        path: path.to_path_buf(),
        message,
    };
    let text = fs::read_to_string(path).map_err(BundleError::io(path, "read the key"))?;
    let mut lines = text.lines();
    if lines.next().map(str::trim) != Some(tag) {
        return Err(bad(format!("the first line is not {tag:?}")));
    }
    let digits = lines.next().map(str::trim).unwrap_or_default();
    let bytes = hex::decode(digits).map_err(|e| bad(format!("line 2 is not hex: {e}")))?;
    bytes
        .try_into()
        .map_err(|b: Vec<u8>| bad(format!("line 2 holds {} bytes, not 32", b.len())))
}

/// Creates `path` (never overwriting) with mode 0600 and writes `bytes` into it.
pub(crate) fn write_private(path: &Path, bytes: &[u8]) -> Result<()> {
    use std::io::Write;
    let mut options = fs::OpenOptions::new();
    options.write(true).create_new(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.mode(0o600);
    }
    let mut file = options
        .open(path)
        .map_err(BundleError::io(path, "create the secret key"))?;
    file.write_all(bytes)
        .map_err(BundleError::io(path, "write the secret key"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_round_trip_through_files_and_refuse_overwrite() {
        let dir = tempfile::tempdir().expect("tempdir");
        let stem = dir.path().join("keys/lab");
        let key = LabKey::generate();
        let (secret, public) = key.write(&stem).expect("write");
        assert_eq!(LabKey::read(&secret).expect("read").public(), key.public());
        assert_eq!(read_public(&public).expect("read pub"), key.public());
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = fs::metadata(&secret).expect("meta").permissions().mode();
            assert_eq!(mode & 0o777, 0o600);
        }
        let again = LabKey::generate().write(&stem).expect_err("overwrite");
        assert!(again.to_string().contains("already exists"), "{again}");
        assert_ne!(LabKey::generate().id(), key.id(), "two keys differ");
    }

    #[test]
    fn trust_store_accepts_only_its_keys() {
        let lab = LabKey::from_seed([7; 32]);
        let other = LabKey::from_seed([8; 32]);
        let store = TrustStore::new(vec![lab.public()]);
        let msg = b"manifest";
        assert_eq!(
            store.check(&lab.public(), msg, &lab.sign(msg)),
            Trust::Valid
        );
        assert_eq!(
            store.check(&lab.public(), b"other", &lab.sign(msg)),
            Trust::BadSignature
        );
        assert_eq!(
            store.check(&other.public(), msg, &other.sign(msg)),
            Trust::UnknownKey
        );
    }

    #[test]
    fn damaged_key_files_name_the_problem() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("bad.pub");
        fs::write(&path, "hello\n").expect("write");
        let err = read_public(&path).expect_err("bad tag");
        assert!(err.to_string().contains("first line"), "{err}");
        fs::write(&path, format!("{PUBLIC_TAG}\nabcd\n")).expect("write");
        let err = read_public(&path).expect_err("short");
        assert!(err.to_string().contains("2 bytes, not 32"), "{err}");
        let err = TrustStore::read(&[dir.path().join("none")]).expect_err("missing");
        assert!(err.to_string().contains("none"), "{err}");
    }
}
