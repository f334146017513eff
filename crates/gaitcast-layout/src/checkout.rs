//! The layout of a checkout: the registry, the rendered reports and the keys, under one root
//! (the folder dataset paths in specs are relative to).

use std::path::{Path, PathBuf};

use crate::device::DeviceName;
use crate::paths::RegistryLayout;

/// A checkout's folders.
///
/// Drawn in ARCHITECTURE.md's *On disk*, the one drawing of the layout.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Checkout {
    root: PathBuf,
}

impl Checkout {
    /// The registry folder's name.
    pub const REGISTRY_DIR: &'static str = "registry";
    /// The folder of rendered reports.
    pub const REPORTS_DIR: &'static str = "reports";
    /// The folder of keys and certificates.
    pub const KEYS_DIR: &'static str = "keys";
    /// The prefix of a comparison page's folder.
    pub const COMPARE_PREFIX: &'static str = "compare-";

    /// The checkout rooted at `root`.
    pub fn new(root: impl Into<PathBuf>) -> Self {
        Self { root: root.into() }
    }

    /// The root folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The registry folder (`registry/`).
    pub fn registry(&self) -> PathBuf {
        self.root.join(Self::REGISTRY_DIR)
    }

    /// The registry's layout.
    pub fn registry_layout(&self) -> RegistryLayout {
        RegistryLayout::new(self.registry())
    }

    /// The folder of rendered reports (`reports/`), the index page in it.
    pub fn reports(&self) -> PathBuf {
        self.root.join(Self::REPORTS_DIR)
    }

    /// The folder of one experiment's pages (`reports/<experiment>/`).
    pub fn experiment_reports(&self, experiment: &str) -> PathBuf {
        self.reports().join(experiment)
    }

    /// The name of a comparison page's folder: `compare-<slug>`.
    pub fn compare_folder(slug: &str) -> String {
        format!("{}{slug}", Self::COMPARE_PREFIX)
    }

    /// The folder of a comparison page (`reports/<folder>/`, the folder named by
    /// [`Self::compare_folder`]).
    pub fn compare_reports(&self, folder: &str) -> PathBuf {
        self.reports().join(folder)
    }

    /// The slug of a comparison folder's name, if it is one.
    pub fn parse_compare_folder(name: &str) -> Option<&str> {
        name.strip_prefix(Self::COMPARE_PREFIX)
    }

    /// The keys folder.
    pub fn keys(&self) -> KeysLayout {
        KeysLayout::new(self.root.join(Self::KEYS_DIR))
    }
}

/// The files of a keys folder (`keys/` by default).
///
/// Drawn in ARCHITECTURE.md's *On disk*, the one drawing of the layout.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct KeysLayout {
    root: PathBuf,
}

impl KeysLayout {
    /// The lab key pair's stem (`.key`, `.pub`), relative to the checkout: the default of
    /// `gaitcast keys generate`.
    pub const DEFAULT_LAB_STEM: &'static str = "keys/lab";
    /// The lab's secret key, relative to the checkout: the default of `--key`.
    pub const DEFAULT_LAB_SECRET: &'static str = "keys/lab.key";
    /// The lab's public key, relative to the checkout: the default of `--trust`.
    pub const DEFAULT_LAB_PUBLIC: &'static str = "keys/lab.pub";
    /// The TLS folder, relative to the checkout: the default of `--tls-dir`.
    pub const DEFAULT_TLS_DIR: &'static str = "keys/tls";
    const SUITS_DIR: &'static str = "suits";
    const TLS_DIR: &'static str = "tls";

    /// The keys folder at `root`.
    pub fn new(root: impl Into<PathBuf>) -> Self {
        Self { root: root.into() }
    }

    /// The folder relative to the current one (`keys/`), as the command-line defaults name it.
    pub fn relative() -> Self {
        Self::new(Checkout::KEYS_DIR)
    }

    /// The root folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The lab key pair's stem (`lab`: `lab.key`, `lab.pub`).
    pub fn lab_stem(&self) -> PathBuf {
        self.root.join("lab")
    }

    /// A suit's key pair's stem (`suits/<device>`: `.key`, `.pub`).
    pub fn suit_stem(&self, device: &DeviceName) -> PathBuf {
        self.root.join(Self::SUITS_DIR).join(device.as_str())
    }

    /// The TLS folder.
    pub fn tls(&self) -> TlsLayout {
        TlsLayout::new(self.root.join(Self::TLS_DIR))
    }

    /// The folder of a role's secret keys (`root/`, `publish/`, `timestamp/`), each key a
    /// `<key id>.key` and `.pub` pair. The root keys belong offline: the lab's commands read
    /// them from wherever `--root-keys` says, this folder by default.
    pub fn role_keys(&self, role: &str) -> PathBuf {
        self.root.join(role)
    }
}

/// The files of a TLS folder (`keys/tls` by default).
///
/// Drawn in ARCHITECTURE.md's *On disk*, the one drawing of the layout.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TlsLayout {
    root: PathBuf,
}

impl TlsLayout {
    const SUITS_DIR: &'static str = "suits";

    /// The TLS folder at `root`.
    pub fn new(root: impl Into<PathBuf>) -> Self {
        Self { root: root.into() }
    }

    /// The root folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The certificate revocation list the CA signed (PEM): every TLS session of the lab, and
    /// of a suit given this folder, refuses the certificates it names.
    pub fn crl(&self) -> PathBuf {
        self.root.join("crl.pem")
    }

    /// The serial numbers (hex, one a line) the CA revoked: what `crl.pem` is made from.
    pub fn revoked(&self) -> PathBuf {
        self.root.join("revoked.txt")
    }

    /// The CA's certificate.
    pub fn ca_cert(&self) -> PathBuf {
        self.root.join("ca.crt")
    }

    /// The CA's private key.
    pub fn ca_key(&self) -> PathBuf {
        self.root.join("ca.key")
    }

    /// The lab's certificate.
    pub fn lab_cert(&self) -> PathBuf {
        self.root.join("lab.crt")
    }

    /// The lab certificate's private key.
    pub fn lab_key(&self) -> PathBuf {
        self.root.join("lab.key")
    }

    /// A suit's certificate.
    pub fn suit_cert(&self, device: &DeviceName) -> PathBuf {
        self.root
            .join(Self::SUITS_DIR)
            .join(format!("{device}.crt"))
    }

    /// A suit certificate's private key.
    pub fn suit_key(&self, device: &DeviceName) -> PathBuf {
        self.root
            .join(Self::SUITS_DIR)
            .join(format!("{device}.key"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_checkout_owns_registry_reports_and_keys() {
        let c = Checkout::new("/c");
        assert_eq!(c.registry(), Path::new("/c/registry"));
        assert_eq!(
            c.registry_layout().db(),
            Path::new("/c/registry/gaitcast.duckdb")
        );
        assert_eq!(c.experiment_reports("x"), Path::new("/c/reports/x"));
        assert_eq!(
            c.compare_reports(&Checkout::compare_folder("a-vs-b")),
            Path::new("/c/reports/compare-a-vs-b")
        );
        assert_eq!(
            Checkout::parse_compare_folder("compare-a-vs-b"),
            Some("a-vs-b")
        );
        assert_eq!(Checkout::parse_compare_folder("x"), None);
        let device = DeviceName::new("suit-1").expect("device");
        let keys = c.keys();
        assert_eq!(keys.lab_stem(), Path::new("/c/keys/lab"));
        assert_eq!(keys.suit_stem(&device), Path::new("/c/keys/suits/suit-1"));
        let tls = keys.tls();
        assert_eq!(tls.ca_cert(), Path::new("/c/keys/tls/ca.crt"));
        assert_eq!(
            tls.suit_key(&device),
            Path::new("/c/keys/tls/suits/suit-1.key")
        );
    }

    #[test]
    fn the_command_line_defaults_are_the_relative_layout() {
        let keys = KeysLayout::relative();
        assert_eq!(keys.lab_stem(), Path::new(KeysLayout::DEFAULT_LAB_STEM));
        assert_eq!(
            keys.lab_stem().with_extension("key"),
            Path::new(KeysLayout::DEFAULT_LAB_SECRET)
        );
        assert_eq!(
            keys.lab_stem().with_extension("pub"),
            Path::new(KeysLayout::DEFAULT_LAB_PUBLIC)
        );
        assert_eq!(keys.tls().root(), Path::new(KeysLayout::DEFAULT_TLS_DIR));
    }
}
