//! Withdrawing TLS certificates: the lab's CA signs a certificate revocation list (X.509 CRL,
//! `<tls dir>/crl.pem`) of every serial it revoked (`<tls dir>/revoked.txt`), which each TLS
//! session of the lab — and of a suit whose TLS folder holds it — checks at every handshake
//! (the patched zenoh TLS link's `crl_file`, see `patches/README.md`).

use std::fs;
use std::path::{Path, PathBuf};

use rcgen::{
    CertificateRevocationListParams, KeyIdMethod, RevocationReason, RevokedCertParams, SerialNumber,
};

use gaitcast_layout::TlsLayout;

use crate::error::{BundleError, Result};
use crate::tls::{at_unix, bad, ca_issuer, read_certificate, unix_now};

/// How long a CRL is said to be current; the lab writes a new one at every revocation.
pub const CRL_VALID_DAYS: i64 = 365;

/// What [`revoke`] did.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Revoked {
    /// The certificate's serial, hex.
    pub serial: String,
    pub common_name: String,
    /// The CRL written.
    pub crl: PathBuf,
    /// Serials the CRL names now.
    pub count: usize,
    /// The serial was revoked already (the CRL is written again all the same).
    pub already: bool,
}

/// The serials revoked so far (lower-case hex, in the order revoked).
pub fn revoked_serials(dir: &Path) -> Result<Vec<String>> {
    let path = TlsLayout::new(dir).revoked();
    match fs::read_to_string(&path) {
        Ok(text) => Ok(text
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty())
            .map(str::to_ascii_lowercase)
            .collect()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Vec::new()),
        Err(e) => Err(BundleError::io(path, "read the revoked serials")(e)),
    }
}

/// Revokes the certificate at `cert` (which the CA under `dir` signed): its serial joins
/// `revoked.txt` and a new `crl.pem`, signed by the CA, names every revoked serial.
pub fn revoke(dir: &Path, cert: &Path) -> Result<Revoked> {
    let info = read_certificate(cert)?;
    let mut serials = revoked_serials(dir)?;
    let already = serials.contains(&info.serial);
    if !already {
        serials.push(info.serial.clone());
        let text: String = serials.iter().map(|s| format!("{s}\n")).collect();
        gaitcast_layout::fs::write_atomic(&TlsLayout::new(dir).revoked(), text.as_bytes())?;
    }
    let crl = write_crl(dir, &serials)?;
    Ok(Revoked {
        serial: info.serial,
        common_name: info.common_name,
        crl,
        count: serials.len(),
        already,
    })
}

/// Writes `crl.pem`: the CA's signed list of `serials`, numbered by the time it was made (so a
/// later list has a higher number).
pub fn write_crl(dir: &Path, serials: &[String]) -> Result<PathBuf> {
    let path = TlsLayout::new(dir).crl();
    let issuer = ca_issuer(dir)?;
    let now = unix_now();
    let mut revoked_certs = Vec::new();
    for serial in serials {
        let bytes = hex::decode(serial)
            .map_err(|e| bad(&TlsLayout::new(dir).revoked(), format!("{serial:?}: {e}")))?;
        revoked_certs.push(RevokedCertParams {
            serial_number: SerialNumber::from_slice(&bytes),
            revocation_time: at_unix(now),
            reason_code: Some(RevocationReason::KeyCompromise),
            invalidity_date: None,
        });
    }
    let params = CertificateRevocationListParams {
        this_update: at_unix(now - 60),
        next_update: at_unix(now + CRL_VALID_DAYS * 86_400),
        crl_number: SerialNumber::from_slice(&(now as u64).to_be_bytes()),
        issuing_distribution_point: None,
        revoked_certs,
        key_identifier_method: KeyIdMethod::Sha256,
    };
    let crl = params
        .signed_by(&issuer)
        .map_err(|e| bad(&path, format!("sign the revocation list: {e}")))?;
    let pem = crl
        .pem()
        .map_err(|e| bad(&path, format!("encode the revocation list: {e}")))?;
    gaitcast_layout::fs::write_atomic(&path, pem.as_bytes())?;
    Ok(path)
}

/// A revocation list checked against a CA: the time it was made (Unix seconds; a later list
/// replaces an earlier one) and how many certificates it names.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CheckedCrl {
    pub this_update_unix: i64,
    pub count: usize,
}

/// Checks that `pem` is one X.509 revocation list signed by the CA whose certificate is at
/// `ca` (what a suit does before it keeps a list it was sent).
pub fn check_crl(pem: &[u8], ca: &Path) -> std::result::Result<CheckedCrl, String> {
    use x509_parser::prelude::FromDer;
    let ca_text = fs::read(ca).map_err(|e| format!("{}: {e}", ca.display()))?;
    let (_, ca_pem) = x509_parser::pem::parse_x509_pem(&ca_text)
        .map_err(|e| format!("{}: not a PEM certificate: {e}", ca.display()))?;
    let ca_cert = ca_pem
        .parse_x509()
        .map_err(|e| format!("{}: not an X.509 certificate: {e}", ca.display()))?;
    let (_, crl_pem) = x509_parser::pem::parse_x509_pem(pem)
        .map_err(|e| format!("not a PEM revocation list: {e}"))?;
    if crl_pem.label != "X509 CRL" {
        return Err(format!("a PEM {:?}, not an X509 CRL", crl_pem.label));
    }
    let (_, crl) =
        x509_parser::revocation_list::CertificateRevocationList::from_der(&crl_pem.contents)
            .map_err(|e| format!("not an X.509 revocation list: {e}"))?;
    crl.verify_signature(ca_cert.public_key())
        .map_err(|e| format!("not signed by the CA {}: {e}", ca.display()))?;
    Ok(CheckedCrl {
        this_update_unix: crl.last_update().timestamp(),
        count: crl.iter_revoked_certificates().count(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tls::{self, Holder};

    #[test]
    fn a_revoked_certificate_is_named_by_the_cas_signed_list() {
        let dir = tempfile::tempdir().expect("tempdir");
        let tls_dir = dir.path().join("tls");
        tls::create_ca(&tls_dir, 30).expect("ca");
        let device = gaitcast_layout::DeviceName::new("suit-1").expect("device");
        let suit = tls::issue(&tls_dir, &Holder::Suit(device), &[], 5).expect("suit");
        let lab = tls::issue(&tls_dir, &Holder::Lab, &[], 5).expect("lab");
        let r = revoke(&tls_dir, &suit.cert).expect("revoke");
        assert_eq!((r.count, r.already), (1, false));
        let again = revoke(&tls_dir, &suit.cert).expect("again");
        assert_eq!((again.count, again.already), (1, true));
        revoke(&tls_dir, &lab.cert).expect("lab");
        let serials = revoked_serials(&tls_dir).expect("serials");
        assert_eq!(serials.len(), 2);
        // The list parses as a CRL signed by the CA and names exactly those serials.
        let pem = fs::read(&r.crl).expect("crl");
        let (_, pem) = x509_parser::pem::parse_x509_pem(&pem).expect("pem");
        let (_, crl) =
            <x509_parser::revocation_list::CertificateRevocationList as x509_parser::prelude::FromDer<_>>::from_der(&pem.contents)
                .expect("crl der");
        let named: Vec<String> = crl
            .iter_revoked_certificates()
            .map(|c| hex::encode(c.raw_serial()))
            .collect();
        assert_eq!(named, serials);
        let issuer = crl
            .issuer()
            .iter_common_name()
            .next()
            .and_then(|c| c.as_str().ok())
            .unwrap_or_default()
            .to_string();
        assert_eq!(
            issuer,
            tls::read_certificate(&suit.ca).expect("ca").common_name
        );
        // Checked against its CA: accepted with its count; against another CA: refused.
        let checked = check_crl(&fs::read(&r.crl).expect("crl"), &suit.ca).expect("checks");
        assert_eq!(checked.count, 2);
        let other = dir.path().join("other");
        tls::create_ca(&other, 30).expect("other ca");
        let e = check_crl(
            &fs::read(&r.crl).expect("crl"),
            &TlsLayout::new(&other).ca_cert(),
        )
        .expect_err("another CA");
        assert!(e.contains("not signed by the CA"), "{e}");
        let e = check_crl(&fs::read(&suit.cert).expect("cert"), &suit.ca).expect_err("a cert");
        assert!(e.contains("not an X509 CRL"), "{e}");
    }
}
