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
//! gaitcast-ack v1
//! device <device>
//! bundle_sha256 <64 hex digits of the bytes received>
//! sequence <the manifest's sequence, decimal, or none>
//! accepted <true | false>
//! code <accepted | already-serving | a rejection code>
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
pub const ACK_TAG: &str = "gaitcast-ack v1";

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
}

/// Why an ack's signature does not authenticate it.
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

impl AckClaim<'_> {
    /// The bytes signed (see the module docs).
    pub fn message(&self) -> Vec<u8> {
        let sequence = self
            .sequence
            .map_or_else(|| "none".to_string(), |s| s.to_string());
        format!(
            "{ACK_TAG}\ndevice {}\nbundle_sha256 {}\nsequence {sequence}\naccepted {}\ncode {}\n",
            self.device, self.bundle_sha256, self.accepted, self.code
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
        match TrustStore::new(vec![*enrolled]).check(enrolled, &self.message(), &signature) {
            Trust::Valid => Ok(()),
            Trust::UnknownKey | Trust::BadSignature => Err(AckProblem::BadSignature {
                enrolled: enrolled_id,
            }),
        }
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
    fn the_message_is_the_documented_lines() {
        let text = String::from_utf8(claim("ab").message()).expect("utf-8");
        assert_eq!(
            text,
            "gaitcast-ack v1\ndevice suit-01\nbundle_sha256 ab\nsequence 3\naccepted true\n\
             code accepted\n"
        );
    }
}
