//! The bridge between the lab and its suits, over zenoh.
//!
//! - [`net`]: zenoh sessions (peer mode, scouting off, explicit endpoints, loopback by
//!   default; off loopback TLS with mutual authentication and zenoh access control by
//!   certificate name, [`Security`]), the key layout under `gaitcast/suits/<device>/`, and the
//!   wire messages;
//! - [`lab`]: publish a bundle and wait for the ack, serve current bundles to late joiners,
//!   ask suits for their signed status;
//! - [`node`]: the suit runtime's network side: receive, verify and atomically install bundles,
//!   answer acks and status, run the streaming pipeline on replayed or zenoh IMU samples and
//!   publish the step classes;
//! - [`suit`]: the suit program's one entry point ([`suit::run`]), shared by the standalone
//!   `gaitcast-suit` binary and `gaitcast suit`;
//! - [`bundle`], [`keys`], [`ack`]: re-exported from `gaitcast-bundle`, which owns the bundle
//!   format, its verification, the lab's and the suits' keys and what an ack signature covers,
//!   without any networking.
//!
//! Only this crate knows zenoh; the suit's signal processing lives in `gaitcast-suit`, the
//! registry of deployments in `gaitcast-registry`, which this crate does not link (a suit
//! carries no database).
//!
//! # Wire
//!
//! Everything that crosses the network, in one place. Keys, per suit (`<device>`: 1 to 64
//! letters, digits, `-` or `_`, checked by [`SuitKeys::new`]):
//!
//! ```text
//! gaitcast/suits/<device>/model    lab → suit   a bundle (put, binary, below); the lab also
//!                                               answers queries here with the suit's current
//!                                               bundle, so a suit that joins late still gets it
//! gaitcast/suits/<device>/ack      suit → lab   JSON Ack for every bundle received
//! gaitcast/suits/<device>/modes    suit → lab   JSON StepMessage at every classified step
//! gaitcast/suits/<device>/status   suit         queryable: JSON SuitStatus (model served, counts),
//!                                               signed; the query's `nonce` parameter (up to
//!                                               64 hex digits) is echoed and signed over
//! gaitcast/suits/<device>/imu      any → suit   JSON ImuMessage, one IMU sample (input mode)
//! gaitcast/suits/<device>/trust    lab → suit   JSON TrustMessage (root mode): roots and a
//!                                               timestamp statement, answered with an Ack
//! gaitcast/suits/*/status          lab          the lab's query for every suit's status, as
//!                                               gaitcast/suits/*/status?nonce=<32 hex digits>
//! ```
//!
//! The JSON messages are the structs of [`net`], field for field (unknown fields are refused):
//!
//! ```text
//! Ack         {"device", "bundle_sha256" (of the bytes received, even garbage), "model_id"
//!              (claimed by the manifest, or null), "accepted", "code" (accepted |
//!              already-serving | a Rejection code), "reason", "serving" (model id or null),
//!              "at" (RFC 3339), "sequence" (the manifest's sequence, or null when no
//!              manifest could be read), "key_id" (the signing suit key's id, or null),
//!              "signature" (hex, 64 bytes: the suit key's ed25519 signature of the ack
//!              claim below, or null: unsigned), "root_version" (the version of the root the
//!              suit trusts, or null: no root), "stale" (true: no valid timestamp statement
//!              within the suit's window)}
//! SuitStatus  {"device", "model_id", "bundle_sha256", "since" (each null while nothing is
//!              served), "accepted", "rejected", "samples", "highest_sequence" (the highest
//!              bundle sequence accepted, or null), "oversized" (payloads over the bundle
//!              limit, also in "rejected"), "dropped" (payloads dropped unanswered: the
//!              receive queue was full), "nonce" (the query's nonce parameter, or null),
//!              "key_id" (the signing suit key's id, or null), "signature" (hex, 64 bytes:
//!              the suit key's ed25519 signature of the status claim below, or null),
//!              "root_version" (or null), "announced_sequence" (the newest sequence the last
//!              valid timestamp statement announced for the suit, or null), "stale"}
//! TrustMessage {"roots" (signed roots, oldest first; those above the suit's version are
//!              applied in order), "timestamp" (a signed timestamp statement, or null),
//!              "crl" (optional: the lab CA's revocation list, PEM; a suit with TLS keeps it
//!              when its CA signed it and it is newer than its own, and checks it at every
//!              connection from then on)}
//! StepMessage {"device", "model_id", "k" (sample index at T2), "leg" (left | right), "t1",
//!              "t2", "t3", "class" (SA | LG | SD), "probs" [3], "gain"}
//! ImuMessage  {"values": {"left_thigh_angle": deg, "right_thigh_angle": deg,
//!              "left_thigh_velocity": deg/s, "right_thigh_velocity": deg/s}}
//! ```
//!
//! A bundle (built and verified by [`bundle`]) is one byte string:
//!
//! ```text
//! "GAITCAST-BUNDLE\0"   16 bytes, the magic
//! header length H       u32, little endian
//! header                H bytes of JSON: {"manifest": "<JSON text>", "signatures":
//!                       [{"public_key": hex, "signature": hex}, …], "trust": TrustMessage
//!                       (optional)}; each ed25519 signature covers the manifest's bytes
//! config.json           manifest.config_len bytes, the model's artifact config
//! weights.bpk           manifest.weights_len bytes, the burn record
//! ```
//!
//! The manifest ([`Manifest`]) is `{"format": "gaitcast-bundle", "format_version": 3,
//! "model_id", "experiment", "model", "arch", "classes", "features", "rate_hz",
//! "target_half", "normalization", "delta", "created_at", "devices" (the suits it is for),
//! "sequence" (u64, issued by the lab per device, one higher at every publication),
//! "expires_at_unix" (u64, seconds since the Unix epoch, UTC), "key_id", "config_len",
//! "config_sha256", "weights_len", "weights_sha256", "test_input", "expected_now",
//! "expected_last"}`. Rejection codes (stable; acks and the registry carry them):
//! `oversized`, `not-a-bundle`, `truncated`, `malformed`, the trust material's own codes
//! (root mode, below), `untrusted-key` (no signature of a trusted key), `bad-signature`,
//! `below-threshold` (fewer valid signatures of distinct trusted keys than the threshold:
//! 1 for trusted keys, the publish role's in root mode), `unsupported-format` (a format
//! other than `gaitcast-bundle` v3: versions 1 and 2, with one signature and no trust
//! material, are refused so), `wrong-device` (`devices` does not name the suit), `expired`
//! (now ≥ `expires_at_unix`), `rollback` (`sequence` ≤ the highest the suit accepted: a
//! replay or an older bundle), `superseded` (`sequence` below the newest the last valid
//! timestamp statement announced for the suit: an update held back), `hash-mismatch`,
//! `contract`, `load`, `test-failed`. The checks run in that order after the size and the
//! frame; the suit persists the highest sequence it accepted.
//!
//! Root mode (a suit started with `--root`): the roots, timestamps and their signatures are
//! those of [`gaitcast_bundle::trust`]: each a `{"signed": "<JSON text>", "signatures":
//! [{"key_id", "signature"}]}`, the signatures over the text's bytes. A root is `{"type":
//! "gaitcast-root", "spec_version": 1, "version", "expires_at_unix", "keys" {key id → public
//! key hex}, "roles" {"root", "publish", "timestamp": {"key_ids", "threshold"}}, "suits"
//! {device → suit public key hex}}`; a timestamp is
//! `{"type": "gaitcast-timestamp", "spec_version": 1, "root_version", "counter", "issued_at",
//! "devices" {device → {"sequence", "model_id"}}}`. The trust codes, in a bundle's ack
//! (the bundle is then refused) or a trust message's: `malformed-trust`, `below-threshold`,
//! `root-not-chained` (a root not signed by a threshold of the trusted root's root keys),
//! `root-version` (not the next version), `root-expired`, `root-omits-device` (a root that
//! no longer lists the suit), `stale-statement` (a timestamp counter not above the last
//! accepted; a bundle served again carries an old one, which is ignored), and for trust
//! messages `trust-accepted` and `no-root` (a suit without a root). A root that changes the
//! publish role's keys resets the suit's sequence floor (recovery from a fast-forward). The
//! header's trust material is not covered by the manifest's signatures (each root and
//! timestamp is signed on its own): whoever alters it on the way can make the suit refuse that
//! delivery, as dropping it would, but not make the suit trust anything. The exact bytes of the bundle the suit serves,
//! received again, are answered `already-serving` (accepted, nothing changes) without being
//! checked again; a newer bundle of the same model is recorded (its sequence) and answered
//! `already-serving` too.
//!
//! An ack is signed by the suit's own key (`gaitcast keys generate --suit <device>`,
//! `gaitcast-suit --key`), never the lab's. The signature covers these bytes, the ack claim
//! ([`ack`]), each line ending in `\n`:
//!
//! ```text
//! gaitcast-ack v2
//! device <device>
//! bundle_sha256 <hex sha256 of the bytes received>
//! sequence <the manifest's sequence, decimal, or none>
//! accepted <true | false>
//! code <the ack's code>
//! root_version <decimal, or none>
//! stale <true | false>
//! ```
//!
//! The lab records a deployment `accepted` only when the ack's signature verifies (ed25519
//! `verify_strict`) under the suit key enrolled at the lab (`gaitcast keys enroll`,
//! `registry/suits/<device>/suit.pub`) over the claim built from the device, sha256 and
//! sequence the lab published and the ack's `accepted` and `code`. `reason`, `serving`,
//! `model_id` and `at` are not signed and are only shown. An ack for the bundle published
//! that is unsigned (`signature` null or absent), names another key, or whose signature does
//! not verify is recorded `unverified-ack` (why in the detail) and never counts; the lab goes
//! on waiting for an authenticated one until its timeout.
//!
//! A status is signed by the same suit key over these lines (every field of the status but
//! `key_id` and `signature`; `none` for a null), each ending in `\n`:
//!
//! ```text
//! gaitcast-status v2
//! device <device>
//! nonce <the query's nonce, or none>
//! model_id <the model served, or none>
//! bundle_sha256 <hex sha256 of the bundle served, or none>
//! since <RFC 3339, or none>
//! highest_sequence <decimal, or none>
//! accepted <decimal>
//! rejected <decimal>
//! samples <decimal>
//! oversized <decimal>
//! dropped <decimal>
//! root_version <decimal, or none>
//! announced_sequence <decimal, or none>
//! stale <true | false>
//! ```
//!
//! The lab (`gaitcast suits --live`) asks with a fresh random nonce and shows a status as
//! authenticated only when its nonce is that one and its signature verifies (`verify_strict`)
//! under the suit key enrolled for its device; anything else is shown with the reason
//! (unsigned, another key, a replayed answer to an older query).
//!
//! Transport: endpoints are `tcp/<host>:<port>` (loopback only, unless
//! `--insecure-plain-tcp`, which warns at every start) or `tls/<host>:<port>`: TLS 1.3 with
//! mutual authentication by certificates of the lab's CA (zenoh's `enable_mtls`; the
//! connecting side checks the listener's certificate against the endpoint's host). The
//! certificate common names are `gaitcast-lab` and `gaitcast-suit-<device>`, and with TLS each
//! session runs zenoh's access control on them ([`net::Access`]): at the lab, a suit's
//! certificate may only put on (and answer for) its own `ack`, `modes` and `status` and
//! declare or ask under its own `gaitcast/suits/<device>/**`, and is sent no data but its own
//! `model` and `trust`; at a suit, only the lab's certificate may put on (or answer for) its
//! `model` and `trust`.
//! Everything else is denied, links without a certificate included; what is denied is dropped
//! by zenoh, silently.
//!
//! Bounds on what a suit receives: its zenoh session reassembles no message over the bundle
//! limit plus 64 KiB (`transport/link/rx/max_message_size`; larger ones are dropped by zenoh,
//! unanswered); a payload over the limit is answered `oversized` from its size alone, never
//! copied or parsed; at most two bundles wait to be verified, and a payload that finds the
//! queue full is dropped unanswered and counted (`dropped`).

pub mod error;
pub mod lab;
pub mod net;
pub mod node;
pub mod suit;

pub use gaitcast_bundle::{ack, bundle, keys, trust};

pub use bundle::{
    Bundle, BundleSource, Contract, Freshness, Manifest, Policy, Rejection, Verified,
};
pub use error::{BridgeError, Result};
pub use gaitcast_bundle::{BundleError, DeviceName, TlsIdentity, crl, tls};
pub use keys::{LabKey, SuitKey, TrustStore};
pub use lab::{Lab, PublishOutcome, check_status};
pub use net::{Access, Ack, Endpoint, NetConfig, Security, SuitKeys, SuitStatus};
pub use node::{NodeConfig, Pace, RunSummary, SuitNode};

#[cfg(test)]
mod tests {
    use crate::net::{ImuMessage, StepMessage};
    use crate::{Ack, Rejection, SuitKeys, SuitStatus};

    /// The crate documentation, where the wire is described.
    const DOCS: &str = include_str!("lib.rs");

    fn fields(value: serde_json::Value) -> Vec<String> {
        value
            .as_object()
            .expect("a JSON object")
            .keys()
            .cloned()
            .collect()
    }

    #[test]
    fn the_wire_documentation_names_every_key_field_and_code() {
        let keys = SuitKeys::new("x").expect("keys");
        for key in [
            keys.model(),
            keys.ack(),
            keys.modes(),
            keys.status(),
            keys.imu(),
            keys.trust(),
        ] {
            let documented = key.replace("/x/", "/<device>/");
            assert!(DOCS.contains(&documented), "{documented} undocumented");
        }
        let ack = Ack {
            device: String::new(),
            bundle_sha256: String::new(),
            model_id: None,
            accepted: true,
            code: String::new(),
            reason: String::new(),
            serving: None,
            at: String::new(),
            sequence: None,
            key_id: None,
            signature: None,
            root_version: None,
            stale: false,
        };
        let status = SuitStatus {
            device: String::new(),
            model_id: None,
            bundle_sha256: None,
            since: None,
            accepted: 0,
            rejected: 0,
            samples: 0,
            highest_sequence: None,
            oversized: 0,
            dropped: 0,
            nonce: None,
            key_id: None,
            signature: None,
            root_version: None,
            announced_sequence: None,
            stale: false,
        };
        let trust = gaitcast_bundle::TrustMaterial::default();
        let step = StepMessage {
            device: String::new(),
            model_id: String::new(),
            k: 0,
            leg: String::new(),
            t1: 0,
            t2: 0,
            t3: 0,
            class: String::new(),
            probs: vec![],
            gain: 0.0,
        };
        let imu = ImuMessage {
            values: Default::default(),
        };
        let messages = [
            ("Ack", serde_json::to_value(&ack)),
            ("SuitStatus", serde_json::to_value(&status)),
            ("StepMessage", serde_json::to_value(&step)),
            ("ImuMessage", serde_json::to_value(&imu)),
            ("TrustMessage", serde_json::to_value(&trust)),
        ];
        let start_of = |name: &str| {
            DOCS.find(&format!("\n//! {name} "))
                .unwrap_or_else(|| panic!("{name} undocumented"))
        };
        for (name, value) in &messages {
            // A message's text runs to the next message's, or to the end of the block.
            let start = start_of(name);
            let end = messages
                .iter()
                .map(|(other, _)| start_of(other))
                .filter(|&s| s > start)
                .chain(DOCS[start..].find("//! ```").map(|e| start + e))
                .min()
                .expect("end");
            let text = &DOCS[start..end];
            for field in fields(value.as_ref().expect("json").clone()) {
                assert!(
                    text.contains(&format!("\"{field}\"")),
                    "{name}.{field} undocumented"
                );
            }
        }
        let rejections = [
            Rejection::Oversized { size: 0, limit: 0 },
            Rejection::NotABundle,
            Rejection::Truncated {
                what: "",
                needed: 0,
                got: 0,
            },
            Rejection::Malformed(String::new()),
            Rejection::UntrustedKey {
                key_id: String::new(),
            },
            Rejection::BadSignature,
            Rejection::UnsupportedFormat {
                format: String::new(),
                version: 0,
            },
            Rejection::WrongDevice {
                device: String::new(),
                devices: vec![],
            },
            Rejection::Expired {
                expires_at_unix: 0,
                now_unix: 0,
            },
            Rejection::Rollback {
                sequence: 0,
                highest: 0,
            },
            Rejection::BelowThreshold {
                valid: 0,
                threshold: 0,
            },
            Rejection::Superseded {
                sequence: 0,
                newest: 0,
            },
            Rejection::HashMismatch {
                what: "",
                expected: String::new(),
                got: String::new(),
            },
            Rejection::Contract(String::new()),
            Rejection::Load(String::new()),
            Rejection::TestFailed(String::new()),
        ];
        // The ack claim's lines, as signed.
        let claim = String::from_utf8(ack.claim().message()).expect("utf-8");
        assert!(DOCS.contains(crate::ack::ACK_TAG), "the ack tag");
        for line in claim.lines().skip(1) {
            let word = line.split(' ').next().expect("a word");
            assert!(
                DOCS.contains(&format!("\n//! {word} <")),
                "the ack claim's {word} line undocumented"
            );
        }
        // The status claim's lines, as signed.
        let claim = String::from_utf8(status.claim().message()).expect("utf-8");
        assert!(DOCS.contains(crate::ack::STATUS_TAG), "the status tag");
        for line in claim.lines().skip(1) {
            let word = line.split(' ').next().expect("a word");
            assert!(
                DOCS.contains(&format!("\n//! {word} <")),
                "the status claim's {word} line undocumented"
            );
        }
        let magic = String::from_utf8_lossy(&crate::bundle::MAGIC[..15]).into_owned();
        assert!(DOCS.contains(&format!("\"{magic}\\0\"")), "the magic");
        assert!(DOCS.contains(&format!("\"format\": \"{}\"", crate::bundle::FORMAT)));
        assert!(DOCS.contains(&format!(
            "\"format_version\": {}",
            crate::bundle::FORMAT_VERSION
        )));
        for r in rejections {
            assert!(
                DOCS.contains(&format!("`{}`", r.code())),
                "{} undocumented",
                r.code()
            );
        }
        use gaitcast_bundle::trust::{RoleName, TrustRejection};
        let trust_rejections = [
            TrustRejection::Malformed {
                what: "",
                message: String::new(),
            },
            TrustRejection::BelowThreshold {
                what: "",
                role: RoleName::Root,
                valid: 0,
                threshold: 0,
            },
            TrustRejection::NotChained {
                version: 0,
                trusted: 0,
                valid: 0,
                threshold: 0,
            },
            TrustRejection::RootVersion {
                version: 0,
                trusted: 0,
            },
            TrustRejection::RootExpired {
                version: 0,
                expires_at_unix: 0,
                now_unix: 0,
            },
            TrustRejection::RootOmitsDevice {
                version: 0,
                device: String::new(),
            },
            TrustRejection::StaleStatement {
                counter: 0,
                last: 0,
            },
        ];
        for r in trust_rejections {
            assert!(
                DOCS.contains(&format!("`{}`", r.code())),
                "{} undocumented",
                r.code()
            );
        }
        for word in ["\"gaitcast-root\"", "\"gaitcast-timestamp\""] {
            assert!(DOCS.contains(word), "{word}");
        }
    }
}
