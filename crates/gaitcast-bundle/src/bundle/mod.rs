//! Model bundles: one signed, self-checking byte string that carries a model to a suit.
//!
//! The byte layout (the magic, a little-endian `u32` header length, the JSON header, then the
//! config and the weights) is described with the rest of the wire in one place, the crate docs
//! of `gaitcast-bridge` (section *Wire*), whose test keeps them in step with [`MAGIC`],
//! [`FORMAT`] and the [`Rejection`] codes defined here.
//!
//! The manifest ([`Manifest`]) names the model and holds its contract (architecture, classes,
//! features, rate, N, normalisation, δ), the sha256 of the config and of the weights, and a
//! test input with the output the model must produce for it. The lab's ed25519 key signs the
//! manifest's exact bytes, so the signature covers the hashes and through them every byte of
//! the payload. The manifest travels as a JSON *string* inside the header so that the bytes
//! verified are the bytes signed, whatever JSON library reads the header.
//!
//! The manifest also binds the bundle to its place in time and space (after TUF and Uptane):
//! the devices it is for (`devices`), a per-device sequence number the lab issues, one higher
//! at every publication (`sequence`), and an expiry (`expires_at_unix`). A suit refuses a
//! bundle for another device (`wrong-device`), one whose sequence is not above the highest it
//! accepted (`rollback`: a replayed older bundle cannot bring an old model back) and an expired
//! one (`expired`: a bundle held back and delivered late). Bundles of format version 1, which
//! carry none of this, are refused as `unsupported-format`.
//!
//! A suit runs [`verify`] before anything else touches the model: size, framing, trusted key
//! and signature, format version, device, expiry and sequence ([`Freshness`]), hashes, the
//! input contract, loading, then the test input through the streaming TCN. Every failure is a [`Rejection`] with a stable code and a reason; the
//! caller keeps serving its current model.

use std::fs;
use std::path::{Path, PathBuf};

use ed25519_dalek::{Signature, VerifyingKey};
use gaitcast_models::artifact::{ArtifactConfig, CONFIG_FILE, WEIGHTS_FILE};
use gaitcast_models::{Normalization, TrainedModel};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::error::{BundleError, Result};
use crate::keys::{LabKey, Trust, TrustStore, key_id};
use crate::trust::{TrustMaterial, TrustRejection};

mod probe;

pub use probe::test_input;
use probe::{batch_outputs, run_test_input};

pub const MAGIC: &[u8; 16] = b"GAITCAST-BUNDLE\0";
pub const FORMAT: &str = "gaitcast-bundle";
/// Version 2 added `devices`, `sequence` and `expires_at_unix`; version 3 a list of signatures
/// (k of the publish role's n keys) and the trust material in the header. Older versions are
/// refused.
pub const FORMAT_VERSION: u32 = 3;
/// How long a bundle is valid by default: seven days from its creation.
pub const DEFAULT_VALID_FOR_S: u64 = 7 * 24 * 3600;
/// Samples in the test input a bundle carries.
pub const TEST_SAMPLES: usize = 90;
/// The largest difference between the suit's and the lab's test output that passes.
pub const TEST_TOLERANCE: f32 = 1e-4;
/// A suit's default limit on a bundle's size.
pub const DEFAULT_MAX_BYTES: usize = 16 << 20;

/// What a bundle says about the model it carries. Signed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    pub format: String,
    pub format_version: u32,
    /// The registry's model id.
    pub model_id: String,
    pub experiment: String,
    /// The model's name in the experiment.
    pub model: String,
    /// `tcn` or `transformer`.
    pub arch: String,
    pub classes: Vec<String>,
    pub features: Vec<String>,
    pub rate_hz: f64,
    /// N: the target window spans offsets −N..=N.
    pub target_half: usize,
    pub normalization: Normalization,
    /// δ in samples: the offset whose estimates self-label new data.
    pub delta: i64,
    pub created_at: String,
    /// The devices (suit names) this bundle is for; a suit not named refuses it.
    pub devices: Vec<String>,
    /// The lab's sequence number for these devices, one higher at every publication; a suit
    /// refuses one not above the highest it accepted.
    pub sequence: u64,
    /// Seconds since the Unix epoch (UTC) after which a suit refuses the bundle.
    pub expires_at_unix: u64,
    /// Who signed: the id of the lab key.
    pub key_id: String,
    pub config_len: usize,
    pub config_sha256: String,
    pub weights_len: usize,
    pub weights_sha256: String,
    /// Raw samples `[t][feature]` in the model's feature order.
    pub test_input: Vec<Vec<f32>>,
    /// The probabilities at offset 0 after each test sample, `[t][class]`.
    pub expected_now: Vec<Vec<f32>>,
    /// The whole target window after the last test sample, `[2N+1][class]` row-major.
    pub expected_last: Vec<f32>,
}

/// The header as it is read: the signatures of format 3, or the single key and signature of
/// format 2 (then refused as `unsupported-format`), and the trust material.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Header {
    manifest: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    signatures: Option<Vec<HeaderSignature>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    public_key: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    signature: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    trust: Option<TrustMaterial>,
}

/// One signature of the manifest: the signing key and its ed25519 signature, hex.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct HeaderSignature {
    public_key: String,
    signature: String,
}

/// Where a bundle's model comes from, for [`build`].
#[derive(Clone, Debug)]
pub struct BundleSource<'a> {
    /// The model's artifact folder (`config.json`, `weights.bpk`).
    pub dir: &'a Path,
    pub model_id: &'a str,
    pub experiment: &'a str,
    pub model: &'a str,
    pub delta: i64,
    /// The devices the bundle is for.
    pub devices: &'a [String],
    /// The sequence number the lab issued for this publication.
    pub sequence: u64,
    /// Seconds from now until the bundle expires.
    pub valid_for_s: u64,
}

/// A built bundle: its bytes and what they say.
#[derive(Clone, Debug)]
pub struct Bundle {
    pub bytes: Vec<u8>,
    pub manifest: Manifest,
    /// The sha256 of `bytes`, hex: what acks quote.
    pub sha256: String,
}

/// Builds the bundle of the model in `source.dir`, signed by `key` alone and carrying no trust
/// material: what a suit that trusts `key` accepts.
pub fn build(source: &BundleSource<'_>, key: &LabKey) -> Result<Bundle> {
    build_signed(source, &[key], None)
}

/// Builds the bundle of the model in `source.dir`, signed by each of `keys` (the publish
/// role's keys the lab holds; at least one) and carrying `trust` (the root chain and the
/// timestamp statement a suit needs to check it) in its header.
pub fn build_signed(
    source: &BundleSource<'_>,
    keys: &[&LabKey],
    trust: Option<TrustMaterial>,
) -> Result<Bundle> {
    let fail = |message: String| BundleError::Build {
        model: source.model_id.to_string(),
        message,
    };
    let config_path = source.dir.join(CONFIG_FILE);
    let config_bytes =
        fs::read(&config_path).map_err(BundleError::io(&config_path, "read the model config"))?;
    let config: ArtifactConfig = serde_json::from_slice(&config_bytes)
        .map_err(|e| fail(format!("{}: {e}", config_path.display())))?;
    let weights_path = source.dir.join(&config.weights);
    let weights =
        fs::read(&weights_path).map_err(BundleError::io(&weights_path, "read the weights"))?;
    let model = TrainedModel::load(source.dir)?;
    let test_input = test_input(&model.meta.features, model.meta.rate_hz, TEST_SAMPLES);
    let (expected_now, expected_last) = batch_outputs(&model, &test_input)?;
    if source.devices.is_empty() {
        return Err(fail("a bundle names at least one device".into()));
    }
    let Some(first_key) = keys.first() else {
        return Err(fail("a bundle is signed by at least one key".into()));
    };
    let manifest = Manifest {
        format: FORMAT.into(),
        format_version: FORMAT_VERSION,
        model_id: source.model_id.into(),
        experiment: source.experiment.into(),
        model: source.model.into(),
        arch: model.meta.architecture.name().into(),
        classes: model
            .meta
            .classes
            .iter()
            .map(|c| c.name().to_string())
            .collect(),
        features: model.meta.features.clone(),
        rate_hz: model.meta.rate_hz,
        target_half: model.meta.architecture.target_half(),
        normalization: model.meta.normalization.clone(),
        delta: source.delta,
        created_at: gaitcast_layout::now_rfc3339(),
        devices: source.devices.to_vec(),
        sequence: source.sequence,
        expires_at_unix: unix_now().saturating_add(source.valid_for_s),
        key_id: first_key.id(),
        config_len: config_bytes.len(),
        config_sha256: sha256_hex(&config_bytes),
        weights_len: weights.len(),
        weights_sha256: sha256_hex(&weights),
        test_input,
        expected_now,
        expected_last,
    };
    let manifest_text =
        serde_json::to_string(&manifest).map_err(|e| fail(format!("manifest: {e}")))?;
    let signatures = keys
        .iter()
        .map(|key| HeaderSignature {
            public_key: hex::encode(key.public().as_bytes()),
            signature: hex::encode(key.sign(manifest_text.as_bytes()).to_bytes()),
        })
        .collect();
    let header = Header {
        manifest: manifest_text,
        signatures: Some(signatures),
        public_key: None,
        signature: None,
        trust,
    };
    let header = serde_json::to_vec(&header).map_err(|e| fail(format!("header: {e}")))?;
    let header_len = u32::try_from(header.len()).map_err(|_| fail("header over 4 GiB".into()))?;
    let mut bytes =
        Vec::with_capacity(MAGIC.len() + 4 + header.len() + config_bytes.len() + weights.len());
    bytes.extend_from_slice(MAGIC);
    bytes.extend_from_slice(&header_len.to_le_bytes());
    bytes.extend_from_slice(&header);
    bytes.extend_from_slice(&config_bytes);
    bytes.extend_from_slice(&weights);
    Ok(Bundle {
        sha256: sha256_hex(&bytes),
        bytes,
        manifest,
    })
}

/// What a suit requires of a model besides a valid signature.
#[derive(Clone, Debug, PartialEq)]
pub struct Contract {
    /// The features the suit can feed, in the order the model must read them.
    pub features: Vec<String>,
    pub rate_hz: f64,
    pub classes: Vec<String>,
}

impl Default for Contract {
    /// The paper's suit: both sagittal thigh angles at 30 Hz, SA / LG / SD.
    fn default() -> Self {
        Self {
            features: vec!["left_thigh_angle".into(), "right_thigh_angle".into()],
            rate_hz: 30.0,
            classes: vec!["SA".into(), "LG".into(), "SD".into()],
        }
    }
}

/// What [`verify`] checks against.
#[derive(Clone, Debug)]
pub struct Policy {
    pub trust: TrustStore,
    pub contract: Contract,
    pub max_bytes: usize,
}

/// What [`verify`] checks a bundle's place against: the suit's device, the highest sequence
/// it accepted, the newest sequence the lab announced for it, and the time now.
#[derive(Clone, Debug, PartialEq)]
pub struct Freshness {
    /// The suit's device name: the manifest must name it.
    pub device: String,
    /// The highest sequence accepted so far (`None`: nothing yet); the bundle's must be above.
    pub highest: Option<u64>,
    /// The newest sequence a valid timestamp statement announced for the device (`None`: none
    /// known); a bundle below it is `superseded`.
    pub newest: Option<u64>,
    /// Seconds since the Unix epoch; `None` skips the expiry check (a suit restoring the
    /// bundle it already serves keeps it past its expiry rather than stop assisting).
    pub now_unix: Option<u64>,
}

impl Freshness {
    /// A bundle arriving now at `device`, which accepted up to `highest`.
    pub fn now(device: &str, highest: Option<u64>) -> Self {
        Self {
            device: device.to_string(),
            highest,
            newest: None,
            now_unix: Some(unix_now()),
        }
    }
}

/// Seconds since the Unix epoch, now.
pub fn unix_now() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs())
}

/// Why a bundle was refused. [`Rejection::code`] is stable, for acks and the registry.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum Rejection {
    #[error("{size} bytes is over the suit's limit of {limit}")]
    Oversized { size: usize, limit: usize },
    #[error("not a gaitcast bundle (the first 16 bytes are not the magic)")]
    NotABundle,
    #[error("truncated: {what} needs {needed} bytes, {got} are there")]
    Truncated {
        what: &'static str,
        needed: usize,
        got: usize,
    },
    #[error("malformed: {0}")]
    Malformed(String),
    #[error("signed by key {key_id}, which this suit does not trust")]
    UntrustedKey { key_id: String },
    #[error("the signature does not match the manifest")]
    BadSignature,
    #[error(
        "{valid} valid signature(s) of distinct trusted keys; the publish role needs {threshold}"
    )]
    BelowThreshold { valid: usize, threshold: usize },
    #[error("format {format} v{version} is not {FORMAT} v{FORMAT_VERSION}")]
    UnsupportedFormat { format: String, version: u32 },
    #[error("the bundle is for {devices:?}, not {device}")]
    WrongDevice {
        device: String,
        devices: Vec<String>,
    },
    #[error("the bundle expired at {expires_at_unix} (Unix seconds); it is {now_unix}")]
    Expired { expires_at_unix: u64, now_unix: u64 },
    #[error(
        "sequence {sequence} is not above {highest}, the highest this suit accepted (a replay \
         or an older bundle)"
    )]
    Rollback { sequence: u64, highest: u64 },
    #[error(
        "sequence {sequence} is below {newest}, the newest the lab's timestamp statement \
         announced for this suit (an update held back and delivered late)"
    )]
    Superseded { sequence: u64, newest: u64 },
    /// The trust material the bundle carries (a root, a timestamp) was refused.
    #[error("trust: {0}")]
    Trust(#[from] TrustRejection),
    #[error("{what} sha256 is {got}, the manifest says {expected}")]
    HashMismatch {
        what: &'static str,
        expected: String,
        got: String,
    },
    #[error("input contract: {0}")]
    Contract(String),
    #[error("the model does not load: {0}")]
    Load(String),
    #[error("test input: {0}")]
    TestFailed(String),
}

impl Rejection {
    pub fn code(&self) -> &'static str {
        match self {
            Self::Oversized { .. } => "oversized",
            Self::NotABundle => "not-a-bundle",
            Self::Truncated { .. } => "truncated",
            Self::Malformed(_) => "malformed",
            Self::UntrustedKey { .. } => "untrusted-key",
            Self::BadSignature => "bad-signature",
            Self::BelowThreshold { .. } => "below-threshold",
            Self::UnsupportedFormat { .. } => "unsupported-format",
            Self::WrongDevice { .. } => "wrong-device",
            Self::Expired { .. } => "expired",
            Self::Rollback { .. } => "rollback",
            Self::Superseded { .. } => "superseded",
            Self::Trust(t) => t.code(),
            Self::HashMismatch { .. } => "hash-mismatch",
            Self::Contract(_) => "contract",
            Self::Load(_) => "load",
            Self::TestFailed(_) => "test-failed",
        }
    }
}

/// A bundle that passed every check, with its model loaded.
#[derive(Debug)]
pub struct Verified {
    pub manifest: Manifest,
    pub model: TrainedModel,
    /// The sha256 of the bundle's bytes.
    pub sha256: String,
    /// The folder the model was unpacked into.
    pub dir: PathBuf,
}

/// The frame of a bundle, read without trusting anything in it.
struct Frame<'a> {
    header: Header,
    payload: &'a [u8],
}

fn frame(bytes: &[u8]) -> Result<Frame<'_>, Rejection> {
    if bytes.len() < MAGIC.len() {
        return Err(if MAGIC.starts_with(bytes) && !bytes.is_empty() {
            Rejection::Truncated {
                what: "the magic",
                needed: MAGIC.len(),
                got: bytes.len(),
            }
        } else {
            Rejection::NotABundle
        });
    }
    if &bytes[..MAGIC.len()] != MAGIC {
        return Err(Rejection::NotABundle);
    }
    let rest = &bytes[MAGIC.len()..];
    let Some(len_bytes) = rest.get(..4) else {
        return Err(Rejection::Truncated {
            what: "the header length",
            needed: MAGIC.len() + 4,
            got: bytes.len(),
        });
    };
    let header_len =
        u32::from_le_bytes([len_bytes[0], len_bytes[1], len_bytes[2], len_bytes[3]]) as usize;
    let Some(header) = rest[4..].get(..header_len) else {
        return Err(Rejection::Truncated {
            what: "the header",
            needed: MAGIC.len() + 4 + header_len,
            got: bytes.len(),
        });
    };
    let header: Header =
        serde_json::from_slice(header).map_err(|e| Rejection::Malformed(format!("header: {e}")))?;
    Ok(Frame {
        header,
        payload: &rest[4 + header_len..],
    })
}

/// Reads a bundle's manifest without verifying it (for listing and diagnostics).
pub fn peek(bytes: &[u8]) -> Result<Manifest, Rejection> {
    let frame = frame(bytes)?;
    serde_json::from_str(&frame.header.manifest)
        .map_err(|e| Rejection::Malformed(format!("manifest: {e}")))
}

/// Checks `bytes` against `policy` and `freshness`, unpacks the model into `staging`
/// (created; the caller moves or removes it) and runs the test input through the streaming
/// TCN. The device, expiry and sequence are checked right after the signature, before any
/// byte of the model is unpacked.
pub fn verify(
    bytes: &[u8],
    policy: &Policy,
    freshness: &Freshness,
    staging: &Path,
) -> Result<Verified, Rejection> {
    if bytes.len() > policy.max_bytes {
        return Err(Rejection::Oversized {
            size: bytes.len(),
            limit: policy.max_bytes,
        });
    }
    let frame = frame(bytes)?;
    let Some(signatures) = &frame.header.signatures else {
        // A format 2 header (one key, one signature): named by its manifest's format.
        let format: FormatOnly = serde_json::from_str(&frame.header.manifest)
            .map_err(|e| Rejection::Malformed(format!("manifest: {e}")))?;
        return Err(Rejection::UnsupportedFormat {
            format: format.format,
            version: format.format_version,
        });
    };
    if frame.header.public_key.is_some() || frame.header.signature.is_some() {
        return Err(Rejection::Malformed(
            "the header has both format 3's signatures and format 2's single signature".into(),
        ));
    }
    check_signatures(signatures, frame.header.manifest.as_bytes(), &policy.trust)?;
    // The format first, read leniently, so that an older bundle (whose manifest lacks this
    // version's fields) is named as such rather than as malformed.
    let format: FormatOnly = serde_json::from_str(&frame.header.manifest)
        .map_err(|e| Rejection::Malformed(format!("manifest: {e}")))?;
    if format.format != FORMAT || format.format_version != FORMAT_VERSION {
        return Err(Rejection::UnsupportedFormat {
            format: format.format,
            version: format.format_version,
        });
    }
    let manifest: Manifest = serde_json::from_str(&frame.header.manifest)
        .map_err(|e| Rejection::Malformed(format!("manifest: {e}")))?;
    check_freshness(&manifest, freshness)?;
    // Lengths come from the (signed) manifest, but are checked as if hostile: their sum may
    // not overflow.
    let Some(needed) = manifest.config_len.checked_add(manifest.weights_len) else {
        return Err(Rejection::Malformed(format!(
            "config_len {} + weights_len {} overflows",
            manifest.config_len, manifest.weights_len
        )));
    };
    if frame.payload.len() < needed {
        return Err(Rejection::Truncated {
            what: "the payload",
            needed: bytes.len() - frame.payload.len() + needed,
            got: bytes.len(),
        });
    }
    if frame.payload.len() > needed {
        return Err(Rejection::Malformed(format!(
            "{} bytes after the payload",
            frame.payload.len() - needed
        )));
    }
    let (config, weights) = frame.payload.split_at(manifest.config_len);
    for (what, part, expected) in [
        ("config", config, &manifest.config_sha256),
        ("weights", weights, &manifest.weights_sha256),
    ] {
        let got = sha256_hex(part);
        if &got != expected {
            return Err(Rejection::HashMismatch {
                what,
                expected: expected.clone(),
                got,
            });
        }
    }
    check_contract(&manifest, &policy.contract)?;
    let model = unpack(config, weights, &manifest, staging)?;
    run_test_input(&model, &manifest)?;
    Ok(Verified {
        manifest,
        model,
        sha256: sha256_hex(bytes),
        dir: staging.to_path_buf(),
    })
}

/// Counts the valid signatures of distinct trusted keys over `message` against the store's
/// threshold. No trusted key at all: `untrusted-key` (the first signer named); trusted keys
/// whose signatures all fail: `bad-signature`; some valid but too few: `below-threshold`.
fn check_signatures(
    signatures: &[HeaderSignature],
    message: &[u8],
    trust: &TrustStore,
) -> Result<(), Rejection> {
    let mut valid = std::collections::BTreeSet::new();
    let mut trusted_seen = false;
    let mut first_untrusted = None;
    for s in signatures {
        let public = hex::decode(&s.public_key)
            .ok()
            .and_then(|b| <[u8; 32]>::try_from(b).ok())
            .and_then(|b| VerifyingKey::from_bytes(&b).ok())
            .ok_or_else(|| Rejection::Malformed("public_key is not an ed25519 key".into()))?;
        let signature = hex::decode(&s.signature)
            .ok()
            .and_then(|b| <[u8; 64]>::try_from(b).ok())
            .map(|b| Signature::from_bytes(&b))
            .ok_or_else(|| Rejection::Malformed("signature is not 64 hex bytes".into()))?;
        match trust.check(&public, message, &signature) {
            Trust::Valid => {
                trusted_seen = true;
                valid.insert(key_id(&public));
            }
            Trust::BadSignature => trusted_seen = true,
            Trust::UnknownKey => {
                first_untrusted.get_or_insert_with(|| key_id(&public));
            }
        }
    }
    if valid.len() >= trust.threshold() {
        return Ok(());
    }
    if !trusted_seen {
        return Err(Rejection::UntrustedKey {
            key_id: first_untrusted.unwrap_or_else(|| "none (unsigned)".into()),
        });
    }
    if valid.is_empty() {
        return Err(Rejection::BadSignature);
    }
    Err(Rejection::BelowThreshold {
        valid: valid.len(),
        threshold: trust.threshold(),
    })
}

/// The trust material a bundle's header carries (`None`: none), read from the frame before
/// anything is verified: the caller checks the roots and the timestamp it holds on their own
/// signatures, then verifies the bundle against the root they leave it with.
pub fn trust_material(bytes: &[u8]) -> Result<Option<TrustMaterial>, Rejection> {
    Ok(frame(bytes)?.header.trust)
}

#[derive(Deserialize)]
struct FormatOnly {
    format: String,
    format_version: u32,
}

/// Device, expiry, then sequence: a bundle for another suit is `wrong-device` whatever its
/// number, and an expired one is `expired` even when it is also old.
pub fn check_freshness(m: &Manifest, f: &Freshness) -> Result<(), Rejection> {
    if !m.devices.iter().any(|d| d == &f.device) {
        return Err(Rejection::WrongDevice {
            device: f.device.clone(),
            devices: m.devices.clone(),
        });
    }
    if let Some(now) = f.now_unix
        && now >= m.expires_at_unix
    {
        return Err(Rejection::Expired {
            expires_at_unix: m.expires_at_unix,
            now_unix: now,
        });
    }
    if let Some(highest) = f.highest
        && m.sequence <= highest
    {
        return Err(Rejection::Rollback {
            sequence: m.sequence,
            highest,
        });
    }
    if let Some(newest) = f.newest
        && m.sequence < newest
    {
        return Err(Rejection::Superseded {
            sequence: m.sequence,
            newest,
        });
    }
    Ok(())
}

fn check_contract(m: &Manifest, c: &Contract) -> Result<(), Rejection> {
    if m.arch != "tcn" {
        return Err(Rejection::Contract(format!(
            "the suit streams TCNs; this bundle holds a {}",
            m.arch
        )));
    }
    if m.features != c.features {
        return Err(Rejection::Contract(format!(
            "the model reads {:?}; the suit feeds {:?}",
            m.features, c.features
        )));
    }
    if (m.rate_hz - c.rate_hz).abs() > 1e-9 {
        return Err(Rejection::Contract(format!(
            "the model runs at {} Hz; the suit samples at {} Hz",
            m.rate_hz, c.rate_hz
        )));
    }
    if m.classes != c.classes {
        return Err(Rejection::Contract(format!(
            "the model emits {:?}; the suit expects {:?}",
            m.classes, c.classes
        )));
    }
    let n = m.target_half as i64;
    if m.delta.abs() > n {
        return Err(Rejection::Contract(format!(
            "δ = {} lies outside the target window ±{n}",
            m.delta
        )));
    }
    Ok(())
}

fn unpack(
    config: &[u8],
    weights: &[u8],
    m: &Manifest,
    dir: &Path,
) -> Result<TrainedModel, Rejection> {
    let load = |e: String| Rejection::Load(e);
    let parsed: ArtifactConfig =
        serde_json::from_slice(config).map_err(|e| load(format!("config.json: {e}")))?;
    if parsed.weights != WEIGHTS_FILE {
        return Err(load(format!(
            "config.json names weights {:?}",
            parsed.weights
        )));
    }
    fs::create_dir_all(dir).map_err(|e| load(format!("{}: {e}", dir.display())))?;
    fs::write(dir.join(WEIGHTS_FILE), weights).map_err(|e| load(e.to_string()))?;
    fs::write(dir.join(CONFIG_FILE), config).map_err(|e| load(e.to_string()))?;
    let model = TrainedModel::load(dir).map_err(|e| load(e.to_string()))?;
    let meta = &model.meta;
    let classes: Vec<String> = meta.classes.iter().map(|c| c.name().to_string()).collect();
    if meta.features != m.features
        || classes != m.classes
        || meta.rate_hz != m.rate_hz
        || meta.normalization != m.normalization
        || meta.architecture.target_half() != m.target_half
    {
        return Err(Rejection::Contract(
            "the manifest's features, classes, rate, normalisation or N disagree with the \
             model's config.json"
                .into(),
        ));
    }
    Ok(model)
}

pub fn sha256_hex(bytes: &[u8]) -> String {
    hex::encode(Sha256::digest(bytes))
}

/// The sha256 of the concatenation of `parts`, hex, without copying them together (a suit
/// hashes an oversized payload in the slices it arrived in).
pub fn sha256_hex_of_parts<'a>(parts: impl IntoIterator<Item = &'a [u8]>) -> String {
    let mut hasher = Sha256::new();
    for part in parts {
        hasher.update(part);
    }
    hex::encode(hasher.finalize())
}
