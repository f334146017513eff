//! A suit's signature over its answer to a bundle: what lets the lab tell the suit's own ack
//! from one any client on the network could write.
//!
//! Each suit holds its own ed25519 key pair (`gaitcast keys generate --suit <device>`, the same
//! file format as the lab's key, [`SuitKey`](crate::keys::SuitKey)); the lab enrolls the
//! public half (`gaitcast keys enroll --suit <device> <path.pub>`). The suit signs an
//! [`AckClaim`], the facts the lab acts on, written as a few text lines
//! ([`AckClaim::message`]) so that an independent implementation can produce the same bytes
//! without a JSON canonicaliser:
//!
//! ```text
//! gaitcast-ack v2
//! device <device>
//! bundle_sha256 <64 hex digits of the bytes received>
//! sequence <the manifest's sequence, decimal, or none>
//! accepted <true | false>
//! code <accepted | already-serving | a rejection code>
//! root_version <the version of the root the suit trusts, or none>
//! stale <true | false: no valid timestamp statement within the suit's window>
//! ```
//!
//! each line ending in `\n`. The lab builds the claim from what *it* published (device,
//! sha256, sequence) and the ack's `accepted` and `code`, and checks the signature with
//! `verify_strict` against the enrolled key ([`AckClaim::verify`]): an ack for another
//! bundle, another sequence or another device, an unsigned one, or one signed by any other key
//! fails, each with its own [`AckProblem`].

use ed25519_dalek::{Signature, VerifyingKey};

use crate::keys::{LabKey, Trust, TrustStore, key_id};

/// The first line of every signed ack message.
pub const ACK_TAG: &str = "gaitcast-ack v2";

/// What a suit's ack signature covers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AckClaim<'a> {
    pub device: &'a str,
    /// The sha256 (hex) of the bytes the suit received.
    pub bundle_sha256: &'a str,
    /// The sequence the manifest of those bytes carries (`None`: no manifest could be read).
    pub sequence: Option<u64>,
    pub accepted: bool,
    pub code: &'a str,
    /// The version of the root the suit trusts (`None`: a suit without a root).
    pub root_version: Option<u64>,
    /// The suit saw no valid timestamp statement within its window.
    pub stale: bool,
}

/// Why an ack's (or a status's) signature does not authenticate it; the texts speak of the
/// ack, the lab's status check says its own ([`AckProblem::for_status`]).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum AckProblem {
    #[error("the ack is unsigned")]
    Unsigned,
    #[error("the ack's signature is malformed: {0}")]
    Malformed(String),
    #[error("the ack is signed by key {key_id}, not by the enrolled suit key {enrolled}")]
    ForeignKey { key_id: String, enrolled: String },
    #[error(
        "the signature is not the enrolled suit key {enrolled}'s over this ack (another key, \
         device, bundle, sequence or answer)"
    )]
    BadSignature { enrolled: String },
}

impl AckProblem {
    /// The problem said of a status instead of an ack.
    pub fn for_status(&self) -> String {
        match self {
            Self::Unsigned => "the status is unsigned".into(),
            Self::Malformed(m) => format!("the status's signature is malformed: {m}"),
            Self::ForeignKey { key_id, enrolled } => format!(
                "the status is signed by key {key_id}, not by the enrolled suit key {enrolled}"
            ),
            Self::BadSignature { enrolled } => format!(
                "the signature is not the enrolled suit key {enrolled}'s over this status (another \
                 key, device, counter or query nonce)"
            ),
        }
    }
}

impl AckClaim<'_> {
    /// The bytes signed (see the module docs).
    pub fn message(&self) -> Vec<u8> {
        let sequence = self
            .sequence
            .map_or_else(|| "none".to_string(), |s| s.to_string());
        let root_version = self
            .root_version
            .map_or_else(|| "none".to_string(), |v| v.to_string());
        format!(
            "{ACK_TAG}\ndevice {}\nbundle_sha256 {}\nsequence {sequence}\naccepted {}\ncode {}\n\
             root_version {root_version}\nstale {}\n",
            self.device, self.bundle_sha256, self.accepted, self.code, self.stale
        )
        .into_bytes()
    }

    /// The suit's signature of the claim, hex (128 digits).
    pub fn sign(&self, key: &LabKey) -> String {
        hex::encode(key.sign(&self.message()).to_bytes())
    }

    /// Checks that `signature` (hex), said to be by the key `key_id_claimed`, is `enrolled`'s
    /// strict signature of this claim.
    pub fn verify(
        &self,
        enrolled: &VerifyingKey,
        key_id_claimed: Option<&str>,
        signature: Option<&str>,
    ) -> Result<(), AckProblem> {
        verify_message(&self.message(), enrolled, key_id_claimed, signature)
    }
}

/// The first line of every signed status message.
pub const STATUS_TAG: &str = "gaitcast-status v2";

/// What a suit's status signature covers: every counter of its status, and the nonce of the
/// query it answers (so that a status captured earlier cannot be replayed as today's).
///
/// ```text
/// gaitcast-status v2
/// device <device>
/// nonce <the query's nonce parameter, or none>
/// model_id <the model served, or none>
/// bundle_sha256 <hex sha256 of the bundle served, or none>
/// since <RFC 3339 time it is served since, or none>
/// highest_sequence <decimal, or none>
/// accepted <decimal>
/// rejected <decimal>
/// samples <decimal>
/// oversized <decimal>
/// dropped <decimal>
/// root_version <decimal, or none>
/// announced_sequence <decimal, or none>
/// stale <true | false>
/// ```
///
/// each line ending in `\n`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StatusClaim<'a> {
    pub device: &'a str,
    pub nonce: Option<&'a str>,
    pub model_id: Option<&'a str>,
    pub bundle_sha256: Option<&'a str>,
    pub since: Option<&'a str>,
    pub highest_sequence: Option<u64>,
    pub accepted: u64,
    pub rejected: u64,
    pub samples: u64,
    pub oversized: u64,
    pub dropped: u64,
    /// The version of the root the suit trusts.
    pub root_version: Option<u64>,
    /// The newest sequence the last valid timestamp statement announced for the suit.
    pub announced_sequence: Option<u64>,
    /// No valid timestamp statement within the suit's window.
    pub stale: bool,
}

impl StatusClaim<'_> {
    /// The bytes signed (see the type's docs).
    pub fn message(&self) -> Vec<u8> {
        let text = |v: Option<&str>| v.unwrap_or("none").to_string();
        let number = |v: Option<u64>| v.map_or_else(|| "none".to_string(), |n| n.to_string());
        format!(
            "{STATUS_TAG}\ndevice {}\nnonce {}\nmodel_id {}\nbundle_sha256 {}\nsince {}\n\
             highest_sequence {}\naccepted {}\nrejected {}\nsamples {}\noversized {}\n\
             dropped {}\nroot_version {}\nannounced_sequence {}\nstale {}\n",
            self.device,
            text(self.nonce),
            text(self.model_id),
            text(self.bundle_sha256),
            text(self.since),
            number(self.highest_sequence),
            self.accepted,
            self.rejected,
            self.samples,
            self.oversized,
            self.dropped,
            number(self.root_version),
            number(self.announced_sequence),
            self.stale
        )
        .into_bytes()
    }

    /// The suit's signature of the claim, hex (128 digits).
    pub fn sign(&self, key: &LabKey) -> String {
        hex::encode(key.sign(&self.message()).to_bytes())
    }

    /// As [`AckClaim::verify`], for a status.
    pub fn verify(
        &self,
        enrolled: &VerifyingKey,
        key_id_claimed: Option<&str>,
        signature: Option<&str>,
    ) -> Result<(), AckProblem> {
        verify_message(&self.message(), enrolled, key_id_claimed, signature)
    }
}

/// Checks that `signature` (hex), said to be by `key_id_claimed`, is `enrolled`'s strict
/// signature of `message`.
fn verify_message(
    message: &[u8],
    enrolled: &VerifyingKey,
    key_id_claimed: Option<&str>,
    signature: Option<&str>,
) -> Result<(), AckProblem> {
    let enrolled_id = key_id(enrolled);
    let Some(signature) = signature else {
        return Err(AckProblem::Unsigned);
    };
    if let Some(claimed) = key_id_claimed
        && claimed != enrolled_id
    {
        return Err(AckProblem::ForeignKey {
            key_id: claimed.to_string(),
            enrolled: enrolled_id,
        });
    }
    let bytes = hex::decode(signature).map_err(|e| AckProblem::Malformed(e.to_string()))?;
    let bytes: [u8; 64] = bytes
        .try_into()
        .map_err(|b: Vec<u8>| AckProblem::Malformed(format!("{} bytes, not 64", b.len())))?;
    let signature = Signature::from_bytes(&bytes);
    // Strict verification, as for bundles (no weak keys, no malleable signatures).
    match TrustStore::new(vec![*enrolled]).check(enrolled, message, &signature) {
        Trust::Valid => Ok(()),
        Trust::UnknownKey | Trust::BadSignature => Err(AckProblem::BadSignature {
            enrolled: enrolled_id,
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn claim(sha: &str) -> AckClaim<'_> {
        AckClaim {
            device: "suit-01",
            bundle_sha256: sha,
            sequence: Some(3),
            accepted: true,
            code: "accepted",
            root_version: Some(2),
            stale: false,
        }
    }

    #[test]
    fn only_the_enrolled_key_over_the_same_claim_verifies() {
        let suit = LabKey::from_seed([1; 32]);
        let other = LabKey::from_seed([2; 32]);
        let c = claim("ab");
        let id = suit.id();
        let sig = c.sign(&suit);
        assert_eq!(c.verify(&suit.public(), Some(&id), Some(&sig)), Ok(()));
        assert_eq!(c.verify(&suit.public(), None, Some(&sig)), Ok(()));
        assert_eq!(
            c.verify(&suit.public(), Some(&id), None),
            Err(AckProblem::Unsigned)
        );
        // Another key, named honestly or claiming the enrolled id.
        let foreign = c.sign(&other);
        assert!(matches!(
            c.verify(&suit.public(), Some(&other.id()), Some(&foreign)),
            Err(AckProblem::ForeignKey { .. })
        ));
        assert!(matches!(
            c.verify(&suit.public(), Some(&id), Some(&foreign)),
            Err(AckProblem::BadSignature { .. })
        ));
        // The suit's real signature, moved to another bundle, sequence, device or answer.
        let moved = [
            claim("cd"),
            AckClaim {
                sequence: Some(4),
                ..claim("ab")
            },
            AckClaim {
                sequence: None,
                ..claim("ab")
            },
            AckClaim {
                device: "suit-02",
                ..claim("ab")
            },
            AckClaim {
                accepted: false,
                code: "rollback",
                ..claim("ab")
            },
            AckClaim {
                stale: true,
                ..claim("ab")
            },
            AckClaim {
                root_version: Some(1),
                ..claim("ab")
            },
        ];
        for m in moved {
            assert!(
                matches!(
                    m.verify(&suit.public(), Some(&id), Some(&sig)),
                    Err(AckProblem::BadSignature { .. })
                ),
                "{m:?}"
            );
        }
        assert!(matches!(
            c.verify(&suit.public(), Some(&id), Some("zz")),
            Err(AckProblem::Malformed(_))
        ));
        assert!(matches!(
            c.verify(&suit.public(), Some(&id), Some("abcd")),
            Err(AckProblem::Malformed(_))
        ));
    }

    #[test]
    fn a_status_signature_covers_every_counter_and_the_nonce() {
        let suit = LabKey::from_seed([3; 32]);
        let status = StatusClaim {
            device: "suit-01",
            nonce: Some("00ff"),
            model_id: Some("abc"),
            bundle_sha256: Some("ab"),
            since: Some("2026-01-01T00:00:00Z"),
            highest_sequence: Some(4),
            accepted: 2,
            rejected: 1,
            samples: 100,
            oversized: 0,
            dropped: 0,
            root_version: Some(3),
            announced_sequence: Some(4),
            stale: false,
        };
        let sig = status.sign(&suit);
        assert_eq!(
            status.verify(&suit.public(), Some(&suit.id()), Some(&sig)),
            Ok(())
        );
        let changed = [
            StatusClaim {
                nonce: Some("00fe"),
                ..status
            },
            StatusClaim {
                nonce: None,
                ..status
            },
            StatusClaim {
                accepted: 3,
                ..status
            },
            StatusClaim {
                model_id: Some("abd"),
                ..status
            },
            StatusClaim {
                device: "suit-02",
                ..status
            },
            StatusClaim {
                dropped: 1,
                ..status
            },
            StatusClaim {
                stale: true,
                ..status
            },
            StatusClaim {
                announced_sequence: Some(5),
                ..status
            },
        ];
        for c in changed {
            assert!(
                matches!(
                    c.verify(&suit.public(), None, Some(&sig)),
                    Err(AckProblem::BadSignature { .. })
                ),
                "{c:?}"
            );
        }
        let text = String::from_utf8(status.message()).expect("utf-8");
        assert!(
            text.starts_with("gaitcast-status v2\ndevice suit-01\nnonce 00ff\n"),
            "{text}"
        );
        assert!(
            text.ends_with("dropped 0\nroot_version 3\nannounced_sequence 4\nstale false\n"),
            "{text}"
        );
    }

    #[test]
    fn the_message_is_the_documented_lines() {
        let text = String::from_utf8(claim("ab").message()).expect("utf-8");
        assert_eq!(
            text,
            "gaitcast-ack v2\ndevice suit-01\nbundle_sha256 ab\nsequence 3\naccepted true\n\
             code accepted\nroot_version 2\nstale false\n"
        );
    }
}
