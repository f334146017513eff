//! Bundles: build → verify, and every way a damaged or foreign bundle is rejected.

mod common;

use common::{resign, split};
use gaitcast_bundle::bundle::{self, Rejection};
use gaitcast_bundle::{LabKey, TrustStore};
use serde_json::Value;

#[test]
fn a_built_bundle_verifies_and_carries_the_same_model() {
    let dir = tempfile::tempdir().expect("tempdir");
    let key = common::lab_key();
    let model_dir = common::model_dir(dir.path(), "m", 1);
    let b = common::build(&model_dir, "model-1", &key);
    assert_eq!(b.manifest.arch, "tcn");
    assert_eq!(b.manifest.features, common::features());
    assert_eq!(b.manifest.classes, ["SA", "LG", "SD"]);
    assert_eq!(b.manifest.target_half, 60);
    assert_eq!(b.manifest.delta, -27);
    assert_eq!(b.manifest.key_id, key.id());
    assert_eq!(b.manifest.test_input.len(), bundle::TEST_SAMPLES);
    assert_eq!(b.manifest.expected_last.len(), 121 * 3);
    assert_eq!(b.sha256, bundle::sha256_hex(&b.bytes));
    assert_eq!(bundle::peek(&b.bytes).expect("peek"), b.manifest);

    let staging = dir.path().join("staging");
    let v = bundle::verify(&b.bytes, &common::policy(&key), &common::fresh(), &staging)
        .expect("verify");
    assert_eq!(v.manifest, b.manifest);
    assert_eq!(v.sha256, b.sha256);
    // The unpacked model is the published one: same outputs on a sequence of test samples.
    let original = common::model(1);
    let cols: Vec<Vec<f32>> = (0..2)
        .map(|f| b.manifest.test_input.iter().map(|s| s[f]).collect())
        .collect();
    let refs: Vec<&[f32]> = cols.iter().map(Vec::as_slice).collect();
    let a = original.predict_columns(&refs).expect("a");
    let c = v.model.predict_columns(&refs).expect("c");
    assert_eq!(a, c);
    // A different model gives a different bundle.
    let other = common::build(&common::model_dir(dir.path(), "n", 2), "model-2", &key);
    assert_ne!(other.manifest.weights_sha256, b.manifest.weights_sha256);
}

#[test]
fn damaged_and_foreign_bundles_are_rejected_with_their_reason() {
    let dir = tempfile::tempdir().expect("tempdir");
    let key = common::lab_key();
    let b = common::build(&common::model_dir(dir.path(), "m", 1), "model-1", &key);
    let policy = common::policy(&key);
    let staging = dir.path().join("staging");
    let reject = |bytes: &[u8]| {
        bundle::verify(bytes, &policy, &common::fresh(), &staging).expect_err("rejected")
    };

    // One flipped bit in the weights: the hash says so.
    let mut altered = b.bytes.clone();
    let last = altered.len() - 10;
    altered[last] ^= 0x01;
    let r = reject(&altered);
    assert!(
        matches!(
            r,
            Rejection::HashMismatch {
                what: "weights",
                ..
            }
        ),
        "{r}"
    );

    // A changed manifest (the rate) under the old signature.
    let (header, _) = split(&b.bytes);
    let manifest = header["manifest"].as_str().expect("manifest");
    let needle = "\"rate_hz\":30.0";
    assert!(manifest.contains(needle), "{manifest:.200}");
    let text = String::from_utf8_lossy(&b.bytes).into_owned();
    let pos = text.find("\\\"rate_hz\\\":30.0").expect("rate in header");
    let mut forged = b.bytes.clone();
    let digit = pos + "\\\"rate_hz\\\":".len();
    forged[digit] = b'6'; // 30 → 60
    let r = reject(&forged);
    assert_eq!(r, Rejection::BadSignature, "{r}");

    // Truncated anywhere: inside the magic, the header, the payload.
    for cut in [8, 18, 200, b.bytes.len() / 2, b.bytes.len() - 1] {
        let r = reject(&b.bytes[..cut]);
        assert_eq!(r.code(), "truncated", "cut at {cut}: {r}");
    }
    assert_eq!(reject(b"hello, suit").code(), "not-a-bundle");
    let mut longer = b.bytes.clone();
    longer.push(0);
    assert_eq!(reject(&longer).code(), "malformed");

    // Oversized: refused before anything is parsed.
    let small = gaitcast_bundle::Policy {
        max_bytes: b.bytes.len() - 1,
        ..policy.clone()
    };
    let r = bundle::verify(&b.bytes, &small, &common::fresh(), &staging).expect_err("oversized");
    assert!(matches!(r, Rejection::Oversized { .. }), "{r}");

    // Signed by a key the suit does not trust.
    let stranger = LabKey::from_seed([9; 32]);
    let foreign = common::build(&common::model_dir(dir.path(), "f", 1), "model-f", &stranger);
    let r = reject(&foreign.bytes);
    assert_eq!(
        r,
        Rejection::UntrustedKey {
            key_id: stranger.id()
        }
    );
    let both = gaitcast_bundle::Policy {
        trust: TrustStore::new(vec![key.public(), stranger.public()]),
        ..policy.clone()
    };
    bundle::verify(&foreign.bytes, &both, &common::fresh(), &staging)
        .expect("trusted once configured");

    // A wrong input contract, validly signed.
    for (edit, expect) in [
        (
            Box::new(|m: &mut Value| m["rate_hz"] = 60.0.into()) as Box<dyn Fn(&mut Value)>,
            "Hz",
        ),
        (
            Box::new(|m: &mut Value| {
                m["features"] = serde_json::json!(["right_thigh_angle", "left_thigh_angle"])
            }),
            "reads",
        ),
        (
            Box::new(|m: &mut Value| m["arch"] = "transformer".into()),
            "TCN",
        ),
        (Box::new(|m: &mut Value| m["delta"] = 99.into()), "outside"),
    ] {
        let r = reject(&resign(&b.bytes, &key, edit));
        assert_eq!(r.code(), "contract", "{r}");
        assert!(r.to_string().contains(expect), "{r}");
    }
    // A suit that feeds other features refuses the model.
    let other_contract = gaitcast_bundle::Policy {
        contract: gaitcast_bundle::Contract {
            features: vec!["left_thigh_angle".into()],
            ..Default::default()
        },
        ..policy.clone()
    };
    let r = bundle::verify(&b.bytes, &other_contract, &common::fresh(), &staging)
        .expect_err("contract");
    assert_eq!(r.code(), "contract");

    // Validly signed, but the expected output is not what the weights produce.
    let wrong = resign(&b.bytes, &key, |m| {
        let v = m["expected_now"][5][0].as_f64().expect("f");
        m["expected_now"][5][0] = (v + 0.01).into();
    });
    let r = reject(&wrong);
    assert_eq!(r.code(), "test-failed", "{r}");
    assert!(r.to_string().contains("differ"), "{r}");

    // The untouched bundle still verifies.
    bundle::verify(&b.bytes, &policy, &common::fresh(), &staging).expect("still fine");
}

#[test]
fn a_bundle_is_bound_to_its_devices_its_sequence_and_its_expiry() {
    let dir = tempfile::tempdir().expect("tempdir");
    let key = common::lab_key();
    let model = common::model_dir(dir.path(), "m", 1);
    let devices = vec!["suit-a".to_string(), "suit-b".to_string()];
    let b = common::build_for(&model, "model-1", &key, &devices, 7);
    assert_eq!(b.manifest.devices, devices);
    assert_eq!(b.manifest.sequence, 7);
    assert_eq!(b.manifest.format_version, bundle::FORMAT_VERSION);
    let now = bundle::unix_now();
    assert!(b.manifest.expires_at_unix >= now + bundle::DEFAULT_VALID_FOR_S - 60);
    let policy = common::policy(&key);
    let staging = dir.path().join("staging");
    let at = |device: &str, highest: Option<u64>| bundle::Freshness::now(device, highest);
    let check = |bytes: &[u8], f: &bundle::Freshness| bundle::verify(bytes, &policy, f, &staging);

    // Every named device takes it while its sequence is new.
    for (device, highest) in [("suit-a", None), ("suit-b", Some(6)), ("suit-a", Some(0))] {
        check(&b.bytes, &at(device, highest)).expect("fresh");
    }
    // Another device, an equal or higher sequence already accepted: refused, with the numbers.
    let r = check(&b.bytes, &at("suit-c", None)).expect_err("wrong device");
    assert_eq!(r.code(), "wrong-device");
    assert!(r.to_string().contains("suit-c"), "{r}");
    for highest in [7, 8, 1000] {
        let r = check(&b.bytes, &at("suit-a", Some(highest))).expect_err("rollback");
        assert_eq!(
            r,
            Rejection::Rollback {
                sequence: 7,
                highest
            }
        );
        assert_eq!(r.code(), "rollback");
    }
    // Expired: validly signed by the lab, but its time is over; a restore (no clock) keeps it.
    let expired = resign(&b.bytes, &key, |m| m["expires_at_unix"] = (now - 1).into());
    let r = check(&expired, &at("suit-a", None)).expect_err("expired");
    assert_eq!(r.code(), "expired", "{r}");
    let restore = bundle::Freshness {
        now_unix: None,
        ..at("suit-a", None)
    };
    check(&expired, &restore).expect("a restore does not check the clock");
    // Changing the devices, the sequence or the expiry breaks the signature.
    for (field, value) in [
        ("devices", serde_json::json!(["suit-c"])),
        ("sequence", serde_json::json!(99)),
        ("expires_at_unix", serde_json::json!(u64::MAX)),
    ] {
        let (mut header, payload) = split(&b.bytes);
        let mut manifest: Value =
            serde_json::from_str(header["manifest"].as_str().expect("manifest")).expect("json");
        manifest[field] = value;
        header["manifest"] = Value::String(manifest.to_string());
        let header = serde_json::to_vec(&header).expect("header");
        let mut bytes = bundle::MAGIC.to_vec();
        bytes.extend_from_slice(&(header.len() as u32).to_le_bytes());
        bytes.extend_from_slice(&header);
        bytes.extend_from_slice(&payload);
        let r = check(&bytes, &at("suit-c", None)).expect_err("forged");
        assert_eq!(r, Rejection::BadSignature, "{field}");
    }
    // A bundle of format version 1 (no devices, sequence or expiry), validly signed: refused
    // with its own code, before its missing fields are looked for.
    let old = resign(&b.bytes, &key, |m| {
        let m = m.as_object_mut().expect("object");
        for field in ["devices", "sequence", "expires_at_unix"] {
            m.remove(field);
        }
        m.insert("format_version".into(), 1.into());
    });
    let r = check(&old, &at("suit-a", None)).expect_err("old format");
    assert_eq!(r.code(), "unsupported-format", "{r}");
    assert!(r.to_string().contains("v1"), "{r}");
    // A bundle the lab announced something newer than: superseded, even though its sequence
    // is above what the suit accepted.
    let announced = bundle::Freshness {
        newest: Some(8),
        ..at("suit-a", Some(3))
    };
    let r = check(&b.bytes, &announced).expect_err("superseded");
    assert_eq!(
        r,
        Rejection::Superseded {
            sequence: 7,
            newest: 8
        }
    );
    let announced = bundle::Freshness {
        newest: Some(7),
        ..at("suit-a", Some(3))
    };
    check(&b.bytes, &announced).expect("the announced bundle itself");
}

#[test]
fn a_bundle_needs_a_threshold_of_distinct_trusted_signatures_and_format_2_is_refused() {
    let dir = tempfile::tempdir().expect("tempdir");
    let model = common::model_dir(dir.path(), "m", 1);
    let keys: Vec<LabKey> = (1..=3u8).map(|i| LabKey::from_seed([i; 32])).collect();
    let stranger = LabKey::from_seed([9; 32]);
    let devices = vec!["suit-1".to_string()];
    let source = |sequence| gaitcast_bundle::BundleSource {
        dir: &model,
        model_id: "model-1",
        experiment: "test",
        model: "tcn",
        delta: -27,
        devices: &devices,
        sequence,
        valid_for_s: bundle::DEFAULT_VALID_FOR_S,
    };
    let two_of_three = gaitcast_bundle::Policy {
        trust: TrustStore::with_threshold(keys.iter().map(LabKey::public).collect(), 2),
        ..common::policy(&keys[0])
    };
    let staging = dir.path().join("staging");
    let verify = |signers: &[&LabKey]| {
        let b = bundle::build_signed(&source(1), signers, None).expect("build");
        bundle::verify(&b.bytes, &two_of_three, &common::fresh(), &staging).map(|_| ())
    };
    verify(&[&keys[0], &keys[2]]).expect("two of three");
    verify(&[&keys[0], &keys[1], &keys[2]]).expect("three of three");
    assert_eq!(
        verify(&[&keys[1]]),
        Err(Rejection::BelowThreshold {
            valid: 1,
            threshold: 2
        })
    );
    // The same key twice counts once; a stranger's signature counts nothing.
    assert_eq!(
        verify(&[&keys[1], &keys[1]])
            .expect_err("one key twice")
            .code(),
        "below-threshold"
    );
    assert_eq!(
        verify(&[&keys[1], &stranger])
            .expect_err("a stranger")
            .code(),
        "below-threshold"
    );
    assert_eq!(
        verify(&[&stranger]),
        Err(Rejection::UntrustedKey {
            key_id: stranger.id()
        })
    );
    // A header of format 2 (one public key, one signature), validly signed by a trusted key:
    // refused as the old format, whatever its manifest says.
    let b = bundle::build_signed(&source(2), &[&keys[0]], None).expect("build");
    let (mut header, payload) = split(&b.bytes);
    let text = header["manifest"].as_str().expect("manifest").to_string();
    let old = header.as_object_mut().expect("object");
    old.remove("signatures");
    old.insert(
        "public_key".into(),
        hex::encode(keys[0].public().as_bytes()).into(),
    );
    old.insert(
        "signature".into(),
        hex::encode(keys[0].sign(text.as_bytes()).to_bytes()).into(),
    );
    let header = serde_json::to_vec(&header).expect("header");
    let mut bytes = bundle::MAGIC.to_vec();
    bytes.extend_from_slice(&(header.len() as u32).to_le_bytes());
    bytes.extend_from_slice(&header);
    bytes.extend_from_slice(&payload);
    let one_key = common::policy(&keys[0]);
    let r = bundle::verify(&bytes, &one_key, &common::fresh(), &staging).expect_err("format 2");
    assert_eq!(r.code(), "unsupported-format", "{r}");
}
