use std::collections::BTreeMap;

use super::*;
use crate::keys::LabKey;

fn key(seed: u8) -> LabKey {
    LabKey::from_seed([seed; 32])
}

/// A root of `version` whose root role is `root_keys` with `threshold`, publish `[publish]`,
/// timestamp `[timestamp]`, listing `suits`.
fn root(
    version: u64,
    root_keys: &[&LabKey],
    threshold: u32,
    publish: &LabKey,
    timestamp: &LabKey,
    suits: &[&str],
) -> Root {
    let mut r = Root {
        kind: ROOT_TYPE.into(),
        spec_version: SPEC_VERSION,
        version,
        expires_at_unix: u64::MAX,
        keys: BTreeMap::new(),
        roles: Roles {
            root: Role {
                key_ids: vec![],
                threshold,
            },
            publish: Role {
                key_ids: vec![],
                threshold: 1,
            },
            timestamp: Role {
                key_ids: vec![],
                threshold: 1,
            },
        },
        suits: suits
            .iter()
            .map(|d| (d.to_string(), hex::encode(key(200).public().as_bytes())))
            .collect(),
    };
    for k in root_keys {
        let id = r.add_key(&k.public());
        r.roles.root.key_ids.push(id);
    }
    let id = r.add_key(&publish.public());
    r.roles.publish.key_ids.push(id);
    let id = r.add_key(&timestamp.public());
    r.roles.timestamp.key_ids.push(id);
    r
}

#[test]
fn a_first_root_needs_a_threshold_of_its_own_distinct_root_keys() {
    let (a, b, c) = (key(1), key(2), key(3));
    let r = root(1, &[&a, &b, &c], 2, &key(10), &key(11), &["suit-1"]);
    TrustedRoot::first(sign_doc(&r, &[&a, &c])).expect("two of three");
    let one = TrustedRoot::first(sign_doc(&r, &[&b])).expect_err("one of three");
    assert_eq!(one.code(), "below-threshold", "{one}");
    // The same key's signature twice counts once.
    let mut doc = sign_doc(&r, &[&b]);
    doc.signatures.push(doc.signatures[0].clone());
    assert_eq!(
        TrustedRoot::first(doc).expect_err("twice").code(),
        "below-threshold"
    );
    // A signature moved onto other bytes does not count.
    let mut doc = sign_doc(&r, &[&a, &b]);
    doc.signed = doc.signed.replace("\"version\":1", "\"version\":7");
    assert_eq!(
        TrustedRoot::first(doc).expect_err("edited").code(),
        "below-threshold"
    );
    // The publish key cannot stand in for a root key.
    let doc = sign_doc(&r, &[&a, &key(10)]);
    assert_eq!(
        TrustedRoot::first(doc).expect_err("wrong role").code(),
        "below-threshold"
    );
}

#[test]
fn a_root_is_well_formed_or_named_malformed() {
    let a = key(1);
    let good = root(1, &[&a], 1, &key(10), &key(11), &[]);
    type Edit = Box<dyn Fn(&mut Root)>;
    let cases: Vec<(Edit, &str)> = vec![
        (Box::new(|r| r.roles.root.threshold = 0), "threshold 0"),
        (Box::new(|r| r.roles.publish.threshold = 2), "threshold 2"),
        (
            Box::new(|r| r.roles.publish.key_ids.push("00ff".into())),
            "not listed",
        ),
        (
            Box::new(|r| {
                let id = r.roles.root.key_ids[0].clone();
                r.roles.root.key_ids.push(id);
            }),
            "twice",
        ),
        (
            Box::new(|r| {
                let (id, _) = r
                    .keys
                    .iter()
                    .next()
                    .map(|(i, k)| (i.clone(), k.clone()))
                    .expect("a key");
                let other = hex::encode(key(99).public().as_bytes());
                r.keys.insert(id, other);
            }),
            "another key's id",
        ),
        (
            Box::new(|r| {
                r.suits.insert("bad name".into(), "00".into());
            }),
            "device name",
        ),
        (Box::new(|r| r.version = 0), "start at 1"),
        (Box::new(|r| r.kind = "tuf-root".into()), "gaitcast-root"),
    ];
    for (edit, words) in cases {
        let mut r = good.clone();
        edit(&mut r);
        let e = TrustedRoot::first(sign_doc(&r, &[&a])).expect_err(words);
        assert_eq!(e.code(), "malformed-trust", "{words}: {e}");
        assert!(e.to_string().contains(words), "{words}: {e}");
    }
}

#[test]
fn a_rotation_needs_a_threshold_of_the_old_keys_and_of_the_new_one_version_at_a_time() {
    let (a, b, c) = (key(1), key(2), key(3));
    let (x, y) = (key(4), key(5));
    let publish = key(10);
    let ts = key(11);
    let v1 = TrustedRoot::first(sign_doc(
        &root(1, &[&a, &b, &c], 2, &publish, &ts, &["suit-1"]),
        &[&a, &b],
    ))
    .expect("v1");
    // v2 hands the root role to x and y (2 of 2).
    let v2 = root(2, &[&x, &y], 2, &publish, &ts, &["suit-1"]);
    let only_new = v1
        .update(sign_doc(&v2, &[&x, &y]), None, Some("suit-1"))
        .expect_err("only the new keys");
    assert_eq!(only_new.code(), "root-not-chained", "{only_new}");
    let old_below = v1
        .update(sign_doc(&v2, &[&a, &x, &y]), None, Some("suit-1"))
        .expect_err("one old key");
    assert_eq!(old_below.code(), "root-not-chained", "{old_below}");
    let new_below = v1
        .update(sign_doc(&v2, &[&a, &b, &x]), None, Some("suit-1"))
        .expect_err("one new key");
    assert_eq!(new_below.code(), "below-threshold", "{new_below}");
    let trusted_v2 = v1
        .update(sign_doc(&v2, &[&a, &c, &x, &y]), None, Some("suit-1"))
        .expect("both thresholds");
    assert_eq!(trusted_v2.version(), 2);
    // Versions go one at a time: v3 over v1 is refused, and so is v2 again.
    let v3 = sign_doc(
        &root(3, &[&x, &y], 2, &publish, &ts, &["suit-1"]),
        &[&x, &y],
    );
    assert_eq!(
        v1.update(v3.clone(), None, None).expect_err("skip").code(),
        "root-version"
    );
    assert_eq!(
        trusted_v2
            .update(sign_doc(&v2, &[&x, &y]), None, None)
            .expect_err("same version")
            .code(),
        "root-version"
    );
    // The chain v1 → v2 → v3 applies in order; a bad link stops it where it is.
    let chain = [sign_doc(&v2, &[&a, &b, &x, &y]), v3.clone()];
    let (last, applied, refused) = v1.apply_chain(&chain, None, Some("suit-1"));
    assert_eq!((last.version(), applied, refused), (3, 2, None));
    let broken = [sign_doc(&v2, &[&x, &y]), v3];
    let (last, applied, refused) = v1.apply_chain(&broken, None, Some("suit-1"));
    assert_eq!((last.version(), applied), (1, 0));
    assert_eq!(refused.expect("refused").code(), "root-not-chained");
}

#[test]
fn a_root_that_withdraws_the_suit_or_has_expired_is_refused_by_it() {
    let a = key(1);
    let (publish, ts) = (key(10), key(11));
    let v1 = TrustedRoot::first(sign_doc(
        &root(1, &[&a], 1, &publish, &ts, &["suit-1", "suit-2"]),
        &[&a],
    ))
    .expect("v1");
    let v2 = sign_doc(&root(2, &[&a], 1, &publish, &ts, &["suit-2"]), &[&a]);
    let e = v1
        .update(v2.clone(), None, Some("suit-1"))
        .expect_err("withdrawn");
    assert_eq!(e.code(), "root-omits-device", "{e}");
    v1.update(v2, None, Some("suit-2"))
        .expect("suit-2 is still listed");
    let mut expired = root(2, &[&a], 1, &publish, &ts, &["suit-1"]);
    expired.expires_at_unix = 100;
    let e = v1
        .update(sign_doc(&expired, &[&a]), Some(101), Some("suit-1"))
        .expect_err("expired");
    assert_eq!(e.code(), "root-expired", "{e}");
    v1.update(sign_doc(&expired, &[&a]), None, Some("suit-1"))
        .expect("without a clock the expiry is not judged");
}

#[test]
fn timestamps_need_the_timestamp_role_and_a_higher_counter() {
    let a = key(1);
    let (publish, ts) = (key(10), key(11));
    let v1 = TrustedRoot::first(sign_doc(
        &root(1, &[&a], 1, &publish, &ts, &["suit-1"]),
        &[&a],
    ))
    .expect("v1");
    let statement = |counter| Timestamp {
        kind: TIMESTAMP_TYPE.into(),
        spec_version: SPEC_VERSION,
        root_version: 1,
        counter,
        issued_at: "2026-12-25T00:00:00Z".into(),
        devices: [(
            "suit-1".to_string(),
            Announced {
                sequence: 4,
                model_id: "model-a".into(),
            },
        )]
        .into(),
    };
    let t = v1
        .check_timestamp(&sign_doc(&statement(5), &[&ts]), Some(4))
        .expect("valid");
    assert_eq!(t.devices["suit-1"].sequence, 4);
    for last in [5, 6] {
        let e = v1
            .check_timestamp(&sign_doc(&statement(5), &[&ts]), Some(last))
            .expect_err("replayed");
        assert_eq!(e.code(), "stale-statement", "{e}");
    }
    for signer in [&publish, &a] {
        let e = v1
            .check_timestamp(&sign_doc(&statement(6), &[signer]), None)
            .expect_err("another role");
        assert_eq!(e.code(), "below-threshold", "{e}");
    }
}

#[test]
fn role_fingerprints_change_exactly_when_the_keys_or_threshold_do() {
    let role = |ids: &[&str], threshold| Role {
        key_ids: ids.iter().map(|s| s.to_string()).collect(),
        threshold,
    };
    let base = role_fingerprint(&role(&["a", "b"], 1));
    assert_eq!(base, role_fingerprint(&role(&["b", "a"], 1)), "order");
    assert_ne!(base, role_fingerprint(&role(&["a", "c"], 1)));
    assert_ne!(base, role_fingerprint(&role(&["a", "b"], 2)));
    assert_ne!(base, role_fingerprint(&role(&["a"], 1)));
}
