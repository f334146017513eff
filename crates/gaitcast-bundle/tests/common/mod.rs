//! Fixtures for bundle tests: untrained TCNs saved as model folders, a fixed lab key, bundles
//! taken apart and signed again. The bridge's tests include this file too (by path), so the
//! fixtures exist once.
#![allow(dead_code)] // each test binary uses a part

use std::path::{Path, PathBuf};

use std::sync::atomic::{AtomicU64, Ordering};

use gaitcast_bundle::bundle::{self, Bundle, BundleSource, Contract, Freshness, MAGIC, Policy};
use gaitcast_bundle::{LabKey, TrustStore};
use gaitcast_data::Class;
use gaitcast_models::model::Network;
use gaitcast_models::{
    Architecture, ComputeDevice, ModelMeta, Normalization, TcnConfig, TrainedModel,
};
use serde_json::Value;

pub fn features() -> Vec<String> {
    vec!["left_thigh_angle".into(), "right_thigh_angle".into()]
}

/// An untrained paper-sized TCN (seeded) with a plausible angle normalisation.
pub fn model(seed: u64) -> TrainedModel {
    let device = ComputeDevice::Flex.device();
    let config = TcnConfig::new(2);
    let tcn = config.init_seeded(&device, seed).expect("init");
    let mut normalization = Normalization::identity(2);
    normalization.mean = vec![10.0, 10.0];
    normalization.std = vec![20.0, 20.0];
    let meta = ModelMeta {
        architecture: Architecture::Tcn(config),
        features: features(),
        classes: Class::ALL.to_vec(),
        rate_hz: 30.0,
        normalization,
        training: None,
    };
    TrainedModel::new(meta, Network::Tcn(tcn), device).expect("model")
}

/// Saves [`model`]`(seed)` under `root/<name>` and returns the folder.
pub fn model_dir(root: &Path, name: &str, seed: u64) -> PathBuf {
    let dir = root.join(name);
    model(seed).save(&dir).expect("save");
    dir
}

pub fn lab_key() -> LabKey {
    LabKey::from_seed([42; 32])
}

/// The devices the tests' suits are called; [`build`] targets all of them.
pub const TEST_DEVICES: &[&str] = &[
    "suit-1", "suit-2", "suit-3", "suit-4", "suit-5", "suit-6", "suit-7", "suit-8", "suit-9",
    "suit-e2e",
];

/// The lab's sequence counter of a test process: every [`build`] takes the next number, so
/// bundles built later are newer, as the lab's registry would number them.
static SEQUENCE: AtomicU64 = AtomicU64::new(0);

/// The next sequence number of this process.
pub fn next_sequence() -> u64 {
    SEQUENCE.fetch_add(1, Ordering::SeqCst) + 1
}

/// A bundle of the model in `dir` for every test device, with the next sequence number, valid
/// for the default time.
pub fn build(dir: &Path, model_id: &str, key: &LabKey) -> Bundle {
    let devices: Vec<String> = TEST_DEVICES.iter().map(|d| d.to_string()).collect();
    build_for(dir, model_id, key, &devices, next_sequence())
}

/// A bundle for `devices` with this `sequence`.
pub fn build_for(
    dir: &Path,
    model_id: &str,
    key: &LabKey,
    devices: &[String],
    sequence: u64,
) -> Bundle {
    bundle::build(
        &BundleSource {
            dir,
            model_id,
            experiment: "test",
            model: "tcn",
            delta: -27,
            devices,
            sequence,
            valid_for_s: bundle::DEFAULT_VALID_FOR_S,
        },
        key,
    )
    .expect("build")
}

/// A first bundle arriving now at `suit-1`.
pub fn fresh() -> Freshness {
    Freshness::now("suit-1", None)
}

pub fn policy(key: &LabKey) -> Policy {
    Policy {
        trust: TrustStore::new(vec![key.public()]),
        contract: Contract::default(),
        max_bytes: bundle::DEFAULT_MAX_BYTES,
    }
}

/// Splits a bundle into (header JSON, payload).
pub fn split(bytes: &[u8]) -> (Value, Vec<u8>) {
    let len = u32::from_le_bytes(bytes[16..20].try_into().expect("len")) as usize;
    let header: Value = serde_json::from_slice(&bytes[20..20 + len]).expect("header");
    (header, bytes[20 + len..].to_vec())
}

/// Rewrites the manifest with `edit` and signs it again with `key`.
pub fn resign(bytes: &[u8], key: &LabKey, edit: impl FnOnce(&mut Value)) -> Vec<u8> {
    let (mut header, payload) = split(bytes);
    let mut manifest: Value =
        serde_json::from_str(header["manifest"].as_str().expect("manifest")).expect("json");
    edit(&mut manifest);
    let text = manifest.to_string();
    header["signatures"] = serde_json::json!([{
        "public_key": hex::encode(key.public().as_bytes()),
        "signature": hex::encode(key.sign(text.as_bytes()).to_bytes()),
    }]);
    header["manifest"] = Value::String(text);
    let header = serde_json::to_vec(&header).expect("header");
    let mut out = MAGIC.to_vec();
    out.extend_from_slice(&(header.len() as u32).to_le_bytes());
    out.extend_from_slice(&header);
    out.extend_from_slice(&payload);
    out
}
