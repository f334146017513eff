//! The lab's TLS certificate authority and the certificates it signs for the lab and each
//! suit: what zenoh's TLS transport uses to authenticate both ends of a link (mutual TLS).
//!
//! `gaitcast keys tls-ca` and `gaitcast keys tls-cert` write PEM files under one folder
//! (`keys/tls` by default):
//!
//! ```text
//! keys/tls/ca.crt                 the lab's CA certificate (copy it to every suit)
//! keys/tls/ca.key                 its private key (mode 0600; it never leaves the lab)
//! keys/tls/lab.crt, lab.key       the lab's certificate, common name `gaitcast-lab`
//! keys/tls/suits/<device>.crt     a suit's certificate, common name `gaitcast-suit-<device>`
//! keys/tls/suits/<device>.key     (copy both, with ca.crt, to that suit)
//! ```
//!
//! Keys are ECDSA P-256 (rcgen's default), private keys PKCS#8 and written 0600. Every
//! certificate names `localhost`, `127.0.0.1` and `::1` as subject alternative names (what
//! loopback endpoints are checked against) and any extra `--san` names or addresses (the
//! lab's host name or address on its network: a suit checks the lab's certificate against
//! the host of the endpoint it connects to). Certificates may serve both as TLS server and
//! client (zenoh peers listen and connect). The common name is what zenoh's access control
//! matches (`cert_common_names`), so it carries the role and the device: [`LAB_COMMON_NAME`],
//! [`suit_common_name`].
//!
//! Nothing here opens a connection: `gaitcast-bridge` hands the files ([`TlsIdentity`]) to
//! zenoh.

use std::fs;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use rcgen::{
    BasicConstraints, CertificateParams, DistinguishedName, DnType, ExtendedKeyUsagePurpose, IsCa,
    Issuer, KeyPair, KeyUsagePurpose,
};
use time::OffsetDateTime;

use gaitcast_layout::{DeviceName, KeysLayout, TlsLayout};

use crate::error::{BundleError, Result};

/// The common name of the lab's certificate.
pub const LAB_COMMON_NAME: &str = "gaitcast-lab";
/// The common name of the CA certificate.
pub const CA_COMMON_NAME: &str = "gaitcast lab CA";
/// Where the certificates live by default (the layout's [`KeysLayout::DEFAULT_TLS_DIR`]).
pub const DEFAULT_TLS_DIR: &str = KeysLayout::DEFAULT_TLS_DIR;
/// The names every certificate holds, for loopback endpoints.
pub const LOOPBACK_NAMES: [&str; 3] = ["localhost", "127.0.0.1", "::1"];
/// How long a CA certificate is valid by default (ten years).
pub const DEFAULT_CA_DAYS: u32 = 3650;
/// How long a lab or suit certificate is valid by default (one year).
pub const DEFAULT_CERT_DAYS: u32 = 365;

/// The common name of a suit's certificate: `gaitcast-suit-<device>`.
pub fn suit_common_name(device: &str) -> String {
    format!("gaitcast-suit-{device}")
}

/// Whom a certificate is for.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Holder {
    Lab,
    Suit(DeviceName),
}

impl Holder {
    pub fn common_name(&self) -> String {
        match self {
            Self::Lab => LAB_COMMON_NAME.to_string(),
            Self::Suit(device) => suit_common_name(device),
        }
    }
}

/// The three files one end of a TLS link needs: the CA it trusts, its own certificate and
/// the certificate's private key (PEM).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TlsIdentity {
    pub ca: PathBuf,
    pub cert: PathBuf,
    pub key: PathBuf,
}

impl TlsIdentity {
    /// The lab's files under `dir`: `ca.crt`, `lab.crt`, `lab.key` ([`TlsLayout`]).
    pub fn lab(dir: &Path) -> Self {
        let tls = TlsLayout::new(dir);
        Self {
            ca: tls.ca_cert(),
            cert: tls.lab_cert(),
            key: tls.lab_key(),
        }
    }

    /// A suit's files under `dir`: `ca.crt`, `suits/<device>.crt`, `suits/<device>.key`
    /// ([`TlsLayout`]).
    pub fn suit(dir: &Path, device: &DeviceName) -> Self {
        let tls = TlsLayout::new(dir);
        Self {
            ca: tls.ca_cert(),
            cert: tls.suit_cert(device),
            key: tls.suit_key(device),
        }
    }

    /// The files of `holder` under `dir`.
    pub fn of(dir: &Path, holder: &Holder) -> Self {
        match holder {
            Holder::Lab => Self::lab(dir),
            Holder::Suit(device) => Self::suit(dir, device),
        }
    }

    /// The identity the flags `--tls-dir`, `--tls-ca`, `--tls-cert`, `--tls-key` name for
    /// `holder`: the folder's files ([`of`](Self::of)), each replaced by its own flag when
    /// given; without a folder all three flags or none (`None`: no TLS).
    pub fn from_flags(
        dir: Option<&Path>,
        ca: Option<&Path>,
        cert: Option<&Path>,
        key: Option<&Path>,
        holder: &Holder,
    ) -> Result<Option<Self>> {
        let base = match dir {
            Some(dir) => Self::of(dir, holder),
            None => match (ca, cert, key) {
                (None, None, None) => return Ok(None),
                (Some(ca), Some(cert), Some(key)) => Self {
                    ca: ca.to_path_buf(),
                    cert: cert.to_path_buf(),
                    key: key.to_path_buf(),
                },
                _ => {
                    let missing: Vec<&str> =
                        [("--tls-ca", ca), ("--tls-cert", cert), ("--tls-key", key)]
                            .iter()
                            .filter(|(_, v)| v.is_none())
                            .map(|(n, _)| *n)
                            .collect();
                    return Err(BundleError::Certificate {
                        path: PathBuf::from(missing.join(", ")),
                        message: "missing: give --tls-dir, or all of --tls-ca, --tls-cert and \
                                  --tls-key"
                            .into(),
                    });
                }
            },
        };
        Ok(Some(Self {
            ca: ca.map_or(base.ca, Path::to_path_buf),
            cert: cert.map_or(base.cert, Path::to_path_buf),
            key: key.map_or(base.key, Path::to_path_buf),
        }))
    }

    /// [`from_flags`](Self::from_flags) for the suit called `device`. Without any flag there is
    /// no TLS and the name is not read here (the suit checks it where it starts, after its trust
    /// store); with one, the name must pass [`DeviceName`] to name the suit's files.
    pub fn suit_from_flags(
        dir: Option<&Path>,
        ca: Option<&Path>,
        cert: Option<&Path>,
        key: Option<&Path>,
        device: &str,
    ) -> Result<Option<Self>> {
        if dir.is_none() && ca.is_none() && cert.is_none() && key.is_none() {
            return Ok(None);
        }
        let holder = Holder::Suit(DeviceName::new(device)?);
        Self::from_flags(dir, ca, cert, key, &holder)
    }

    /// Reads the three files and checks that they are what they claim: a CA certificate, a
    /// certificate, a private key, all PEM. Returns the certificate's common name (what the
    /// other end's access control sees) and its expiry (seconds since the Unix epoch).
    /// The CA's revocation list beside its certificate (`crl.pem` in the CA's folder), when
    /// there is one: every handshake of a session with this identity checks the other side's
    /// certificate against it.
    pub fn crl(&self) -> Option<PathBuf> {
        let dir = self.ca.parent()?;
        let path = TlsLayout::new(dir).crl();
        path.is_file().then_some(path)
    }

    pub fn check(&self) -> Result<CertInfo> {
        read_certificate(&self.ca)?;
        let info = read_certificate(&self.cert)?;
        let key = read_text(&self.key, "read the private key")?;
        KeyPair::from_pem(&key)
            .map_err(|e| bad(&self.key, format!("not a PEM private key: {e}")))?;
        Ok(info)
    }
}

/// What a certificate says about itself.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CertInfo {
    pub common_name: String,
    /// The subject alternative names, as text (`localhost`, `127.0.0.1`, …).
    pub names: Vec<String>,
    pub not_after_unix: i64,
    /// The issuer's common name.
    pub issuer: String,
    pub is_ca: bool,
    /// The serial number, hex (lower case, no separators): what a revocation list names.
    pub serial: String,
}

/// Reads a PEM certificate and what it names.
pub fn read_certificate(path: &Path) -> Result<CertInfo> {
    let text = read_text(path, "read the certificate")?;
    let (_, pem) = x509_parser::pem::parse_x509_pem(text.as_bytes())
        .map_err(|e| bad(path, format!("not a PEM certificate: {e}")))?;
    let cert = pem
        .parse_x509()
        .map_err(|e| bad(path, format!("not an X.509 certificate: {e}")))?;
    let cn = |name: &x509_parser::x509::X509Name<'_>| {
        name.iter_common_name()
            .next()
            .and_then(|c| c.as_str().ok())
            .unwrap_or_default()
            .to_string()
    };
    let names = cert
        .subject_alternative_name()
        .ok()
        .flatten()
        .map(|san| {
            san.value
                .general_names
                .iter()
                .map(|n| match n {
                    x509_parser::extensions::GeneralName::DNSName(d) => d.to_string(),
                    x509_parser::extensions::GeneralName::IPAddress(b) => ip_text(b),
                    other => format!("{other:?}"),
                })
                .collect()
        })
        .unwrap_or_default();
    Ok(CertInfo {
        common_name: cn(cert.subject()),
        names,
        not_after_unix: cert.validity().not_after.timestamp(),
        issuer: cn(cert.issuer()),
        is_ca: cert.is_ca(),
        serial: hex::encode(cert.raw_serial()),
    })
}

fn ip_text(bytes: &[u8]) -> String {
    if let Ok(v4) = <[u8; 4]>::try_from(bytes) {
        std::net::Ipv4Addr::from(v4).to_string()
    } else if let Ok(v6) = <[u8; 16]>::try_from(bytes) {
        std::net::Ipv6Addr::from(v6).to_string()
    } else {
        hex::encode(bytes)
    }
}

/// The CA files under `dir`.
pub fn ca_paths(dir: &Path) -> (PathBuf, PathBuf) {
    let tls = TlsLayout::new(dir);
    (tls.ca_cert(), tls.ca_key())
}

/// Creates the lab's CA under `dir` (`ca.crt`, `ca.key` 0600), valid for `days`; refuses to
/// overwrite an existing one (every certificate it signed would stop verifying).
pub fn create_ca(dir: &Path, days: u32) -> Result<(PathBuf, PathBuf)> {
    let (cert_path, key_path) = ca_paths(dir);
    refuse_existing(&[&cert_path, &key_path])?;
    let key = KeyPair::generate().map_err(|e| bad(&key_path, format!("generate a key: {e}")))?;
    let mut params = CertificateParams::default();
    params.distinguished_name = DistinguishedName::new();
    params
        .distinguished_name
        .push(DnType::CommonName, CA_COMMON_NAME);
    // It signs leaf certificates only: no intermediate CA below it.
    params.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    params.key_usages = vec![
        KeyUsagePurpose::KeyCertSign,
        KeyUsagePurpose::CrlSign,
        KeyUsagePurpose::DigitalSignature,
    ];
    set_validity(&mut params, days);
    let cert = params
        .self_signed(&key)
        .map_err(|e| bad(&cert_path, format!("sign the CA certificate: {e}")))?;
    create_parent(&cert_path)?;
    write_private(&key_path, key.serialize_pem().as_bytes())?;
    fs::write(&cert_path, cert.pem())
        .map_err(BundleError::io(&cert_path, "write the CA certificate"))?;
    Ok((cert_path, key_path))
}

/// Signs a certificate for `holder` with the CA under `dir` and writes it with its new
/// private key ([`TlsIdentity::of`]); `extra_names` (host names or IP addresses) join the
/// loopback ones. Refuses to overwrite an existing certificate or key.
pub fn issue(
    dir: &Path,
    holder: &Holder,
    extra_names: &[String],
    days: u32,
) -> Result<TlsIdentity> {
    let now = unix_now();
    issue_between(
        dir,
        holder,
        extra_names,
        now - 60,
        now + i64::from(days) * 86_400,
    )
}

/// [`issue`] with an explicit validity, `not_before_unix` to `not_after_unix` (seconds since
/// the Unix epoch): how the tests make a certificate that has already expired.
pub fn issue_between(
    dir: &Path,
    holder: &Holder,
    extra_names: &[String],
    not_before_unix: i64,
    not_after_unix: i64,
) -> Result<TlsIdentity> {
    let issuer = ca_issuer(dir)?;
    let identity = TlsIdentity::of(dir, holder);
    refuse_existing(&[&identity.cert, &identity.key])?;

    let mut names: Vec<String> = LOOPBACK_NAMES.iter().map(|n| n.to_string()).collect();
    for name in extra_names {
        if !is_san(name) {
            return Err(BundleError::Certificate {
                path: dir.to_path_buf(),
                message: format!(
                    "subject alternative name {name:?}: give an IP address or a DNS name \
                     (labels of letters, digits and '-', separated by dots)"
                ),
            });
        }
        if !names.contains(name) {
            names.push(name.clone());
        }
    }
    let mut params =
        CertificateParams::new(names.clone()).map_err(|e| BundleError::Certificate {
            path: identity.cert.clone(),
            message: format!("subject alternative names {names:?}: {e}"),
        })?;
    params.distinguished_name = DistinguishedName::new();
    params
        .distinguished_name
        .push(DnType::CommonName, holder.common_name());
    params.is_ca = IsCa::ExplicitNoCa;
    params.key_usages = vec![KeyUsagePurpose::DigitalSignature];
    params.extended_key_usages = vec![
        ExtendedKeyUsagePurpose::ServerAuth,
        ExtendedKeyUsagePurpose::ClientAuth,
    ];
    params.use_authority_key_identifier_extension = true;
    params.not_before = at_unix(not_before_unix);
    params.not_after = at_unix(not_after_unix);
    let key =
        KeyPair::generate().map_err(|e| bad(&identity.key, format!("generate a key: {e}")))?;
    let cert = params
        .signed_by(&key, &issuer)
        .map_err(|e| bad(&identity.cert, format!("sign the certificate: {e}")))?;
    create_parent(&identity.cert)?;
    write_private(&identity.key, key.serialize_pem().as_bytes())?;
    fs::write(&identity.cert, cert.pem())
        .map_err(BundleError::io(&identity.cert, "write the certificate"))?;
    Ok(identity)
}

/// An IP address, or a DNS name: dot-separated labels of 1 to 63 letters, digits and '-' that
/// neither start nor end with '-', 253 characters at most. rcgen would take any string and
/// write it as a DNS name no TLS client can ever match.
fn is_san(name: &str) -> bool {
    if name.parse::<std::net::IpAddr>().is_ok() {
        return true;
    }
    !name.is_empty()
        && name.len() <= 253
        && name.split('.').all(|label| {
            !label.is_empty()
                && label.len() <= 63
                && !label.starts_with('-')
                && !label.ends_with('-')
                && label.chars().all(|c| c.is_ascii_alphanumeric() || c == '-')
        })
}

/// From a minute ago (clocks differ a little) to `days` from now.
fn set_validity(params: &mut CertificateParams, days: u32) {
    let now = unix_now();
    params.not_before = at_unix(now - 60);
    params.not_after = at_unix(now + i64::from(days) * 86_400);
}

pub(crate) fn unix_now() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap_or(Duration::ZERO)
        .as_secs() as i64
}

pub(crate) fn at_unix(secs: i64) -> OffsetDateTime {
    OffsetDateTime::from_unix_timestamp(secs).unwrap_or(OffsetDateTime::UNIX_EPOCH)
}

/// The CA under `dir` as an rcgen issuer (its certificate and key).
pub(crate) fn ca_issuer(dir: &Path) -> Result<Issuer<'static, KeyPair>> {
    let (ca_cert_path, ca_key_path) = ca_paths(dir);
    let ca_cert = read_text(
        &ca_cert_path,
        "read the CA certificate (create it with `gaitcast keys tls-ca`)",
    )?;
    let ca_key_text = read_text(&ca_key_path, "read the CA key")?;
    let ca_key = KeyPair::from_pem(&ca_key_text)
        .map_err(|e| bad(&ca_key_path, format!("not a PEM private key: {e}")))?;
    Issuer::from_ca_cert_pem(&ca_cert, ca_key)
        .map_err(|e| bad(&ca_cert_path, format!("not a CA certificate: {e}")))
}

pub(crate) fn bad(path: &Path, message: String) -> BundleError {
    BundleError::Certificate {
        path: path.to_path_buf(),
        message,
    }
}

pub(crate) fn read_text(path: &Path, what: &'static str) -> Result<String> {
    fs::read_to_string(path).map_err(BundleError::io(path, what))
}

fn refuse_existing(paths: &[&PathBuf]) -> Result<()> {
    for path in paths {
        if path.exists() {
            return Err(bad(
                path,
                "already exists; remove it first to replace it".into(),
            ));
        }
    }
    Ok(())
}

fn create_parent(path: &Path) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        fs::create_dir_all(dir).map_err(BundleError::io(dir, "create the certificate folder"))?;
    }
    Ok(())
}

fn write_private(path: &Path, bytes: &[u8]) -> Result<()> {
    create_parent(path)?;
    crate::keys::write_private(path, bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ca_signs_lab_and_suit_certificates_that_name_their_holder() {
        let dir = tempfile::tempdir().expect("tempdir");
        let tls = dir.path().join("tls");
        let (ca_crt, ca_key) = create_ca(&tls, 30).expect("ca");
        let ca = read_certificate(&ca_crt).expect("ca cert");
        assert!(ca.is_ca);
        assert_eq!(ca.common_name, CA_COMMON_NAME);
        let lab = issue(
            &tls,
            &Holder::Lab,
            &["lab.example".into(), "10.1.2.3".into()],
            5,
        )
        .expect("lab");
        let suit = issue(
            &tls,
            &Holder::Suit(DeviceName::new("suit-01").expect("device")),
            &[],
            5,
        )
        .expect("suit");
        assert_eq!(suit.cert, tls.join("suits/suit-01.crt"));
        let lab_info = lab.check().expect("lab files");
        assert_eq!(lab_info.common_name, "gaitcast-lab");
        assert_eq!(lab_info.issuer, CA_COMMON_NAME);
        assert!(!lab_info.is_ca);
        for name in ["localhost", "127.0.0.1", "::1", "lab.example", "10.1.2.3"] {
            assert!(
                lab_info.names.contains(&name.to_string()),
                "{name}: {:?}",
                lab_info.names
            );
        }
        let suit_info = suit.check().expect("suit files");
        assert_eq!(suit_info.common_name, "gaitcast-suit-suit-01");
        assert!(!suit_info.names.contains(&"lab.example".to_string()));
        // Five days from now, give or take the minute of slack.
        let now = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .expect("clock")
            .as_secs() as i64;
        assert!((suit_info.not_after_unix - (now + 5 * 86_400)).abs() < 120);

        // The suit's certificate verifies under the CA's key, and not under another CA's.
        let der = |p: &Path| {
            let text = fs::read_to_string(p).expect("read");
            x509_parser::pem::parse_x509_pem(text.as_bytes())
                .expect("pem")
                .1
                .contents
        };
        let (ca_der, suit_der) = (der(&ca_crt), der(&suit.cert));
        let (_, ca_x509) = x509_parser::parse_x509_certificate(&ca_der).expect("ca");
        let (_, suit_x509) = x509_parser::parse_x509_certificate(&suit_der).expect("suit");
        suit_x509
            .verify_signature(Some(ca_x509.public_key()))
            .expect("signed by the CA");
        let other = dir.path().join("other");
        let (other_crt, _) = create_ca(&other, 30).expect("other ca");
        let other_der = der(&other_crt);
        let (_, other_x509) = x509_parser::parse_x509_certificate(&other_der).expect("other");
        assert!(
            suit_x509
                .verify_signature(Some(other_x509.public_key()))
                .is_err()
        );

        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            for key in [&ca_key, &lab.key, &suit.key] {
                let mode = fs::metadata(key).expect("meta").permissions().mode();
                assert_eq!(mode & 0o777, 0o600, "{}", key.display());
            }
        }
        // Nothing is overwritten.
        let again = create_ca(&tls, 30).expect_err("ca again");
        assert!(
            again.to_string().contains("ca.crt: already exists"),
            "{again}"
        );
        let again = issue(&tls, &Holder::Lab, &[], 5).expect_err("lab again");
        assert!(
            again.to_string().contains("lab.crt: already exists"),
            "{again}"
        );
    }

    #[test]
    fn bad_inputs_name_the_file_or_the_value() {
        let dir = tempfile::tempdir().expect("tempdir");
        let e = issue(dir.path(), &Holder::Lab, &[], 5).expect_err("no ca");
        assert!(e.to_string().contains("ca.crt"), "{e}");
        create_ca(dir.path(), 5).expect("ca");
        // A bad device name cannot reach `issue`: the one type refuses it.
        let e = DeviceName::new("a/b").expect_err("device");
        assert!(e.to_string().contains("\"a/b\""), "{e}");
        let e = issue(dir.path(), &Holder::Lab, &["not a name!".into()], 5).expect_err("san");
        assert!(e.to_string().contains("not a name!"), "{e}");
        fs::write(dir.path().join("lab.crt"), "garbage").expect("write");
        fs::write(dir.path().join("lab.key"), "garbage").expect("write");
        let e = TlsIdentity::lab(dir.path()).check().expect_err("garbage");
        assert!(
            e.to_string().contains("lab.crt: not a PEM certificate"),
            "{e}"
        );
    }

    #[test]
    fn a_suits_flags_read_its_name_only_when_they_name_tls() {
        // No flag: no TLS, and the name is left to the suit's own start.
        assert_eq!(
            TlsIdentity::suit_from_flags(None, None, None, None, "a/b").expect("no tls"),
            None
        );
        let dir = Path::new("/k/tls");
        let e = TlsIdentity::suit_from_flags(Some(dir), None, None, None, "a/b")
            .expect_err("a bad name with TLS");
        assert!(
            e.to_string().contains(gaitcast_layout::DEVICE_NAME_RULE),
            "{e}"
        );
        let id = TlsIdentity::suit_from_flags(Some(dir), None, None, None, "suit-1")
            .expect("tls")
            .expect("some");
        assert_eq!(id.cert, Path::new("/k/tls/suits/suit-1.crt"));
    }
}
