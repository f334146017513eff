//! The root of trust over real zenoh sessions on loopback: a suit enrolled with a root, and
//! every attack on it refused with the serving model still serving — a bundle signed by a
//! revoked key, a root below threshold, a rotation signed only by the new keys, a fast-forward
//! recovered by rotating the publish key, a withheld update (stale within the window, the late
//! bundle superseded), a replayed timestamp, a root that withdraws the suit, and the lab's
//! refusal of a withdrawn suit's ack.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use gaitcast_bridge::bundle::{self, Bundle, BundleSource};
use gaitcast_bridge::node::{NodeConfig, SuitNode};
use gaitcast_bridge::{Lab, LabKey, NetConfig, PublishOutcome, SuitKeys};
use gaitcast_bundle::trust::{
    Announced, RoleKeys, RoleName, Root, SignedDoc, Timestamp, TrustMaterial, sign_doc,
};

const ACK_TIMEOUT: Duration = Duration::from_secs(20);
const DEVICE: &str = "suit-1";

/// The lab's keys: three offline root keys (2 of 3 sign a root), publish and timestamp keys.
struct Keys {
    root: Vec<LabKey>,
    publish: Vec<LabKey>,
    timestamp: LabKey,
}

fn keys() -> Keys {
    Keys {
        root: (1..=3u8).map(|i| LabKey::from_seed([i; 32])).collect(),
        publish: (11..=13u8).map(|i| LabKey::from_seed([i; 32])).collect(),
        timestamp: LabKey::from_seed([21; 32]),
    }
}

fn role(keys: &[&LabKey], threshold: u32) -> RoleKeys {
    RoleKeys {
        keys: keys.iter().map(|k| k.public()).collect(),
        threshold,
    }
}

/// Root v1: root keys 0..3 (2 of 3), publish key 0, the timestamp key, suit-1 enrolled.
fn first_root(k: &Keys) -> Root {
    let mut root = Root::first_version(
        &role(&k.root.iter().collect::<Vec<_>>(), 2),
        &role(&[&k.publish[0]], 1),
        &role(&[&k.timestamp], 1),
        u64::MAX,
    );
    root.enroll_suit(DEVICE, &common::suit_key().public());
    root
}

fn statement(k: &Keys, root_version: u64, counter: u64, sequence: u64) -> SignedDoc {
    let devices = BTreeMap::from([(
        DEVICE.to_string(),
        Announced {
            sequence,
            model_id: format!("model-{sequence}"),
        },
    )]);
    let t = Timestamp::new(
        root_version,
        counter,
        devices,
        "2026-12-25T00:00:00Z".into(),
    );
    sign_doc(&t, &[&k.timestamp])
}

/// A bundle of the model in `dir` for suit-1 with `sequence`, signed by `signers`, carrying
/// `trust`.
fn bundle(dir: &Path, sequence: u64, signers: &[&LabKey], trust: TrustMaterial) -> Bundle {
    let devices = [DEVICE.to_string()];
    let id = format!("model-{sequence}");
    bundle::build_signed(
        &BundleSource {
            dir,
            model_id: &id,
            experiment: "test",
            model: "tcn",
            delta: -27,
            devices: &devices,
            sequence,
            valid_for_s: bundle::DEFAULT_VALID_FOR_S,
        },
        signers,
        Some(trust),
    )
    .expect("build")
}

fn lab(port: u16) -> Lab {
    Lab::open(&NetConfig {
        listen: vec![format!("tcp/127.0.0.1:{port}")],
        connect: vec![],
    })
    .expect("lab session")
}

fn suit(port: u16, state: &Path, root: &SignedDoc, window: Option<Duration>) -> SuitNode {
    SuitNode::start(NodeConfig {
        device: DEVICE.into(),
        net: NetConfig {
            listen: vec![],
            connect: vec![format!("tcp/127.0.0.1:{port}")],
        },
        security: Default::default(),
        // Root mode: the trust store below is never read.
        policy: common::policy(&LabKey::from_seed([99; 32])),
        state_dir: state.to_path_buf(),
        pipeline: Default::default(),
        identity: Some(common::suit_key()),
        root: Some(root.clone()),
        freshness_window: window,
    })
    .expect("suit node")
}

fn answer(lab: &Lab, b: &Bundle) -> PublishOutcome {
    let keys = SuitKeys::new(DEVICE).expect("keys");
    lab.publish(&keys, b, Some(&common::suit_key().public()), ACK_TIMEOUT)
        .expect("publish")
}

fn push(lab: &Lab, material: TrustMaterial) -> PublishOutcome {
    let keys = SuitKeys::new(DEVICE).expect("keys");
    lab.push_trust(
        &keys,
        &material,
        Some(&common::suit_key().public()),
        ACK_TIMEOUT,
    )
    .expect("push trust")
}

fn code(outcome: &PublishOutcome) -> String {
    outcome.ack().map(|a| a.code.clone()).unwrap_or_default()
}

struct Models {
    _dir: tempfile::TempDir,
    dirs: Vec<PathBuf>,
    state: PathBuf,
}

fn models() -> Models {
    let dir = tempfile::tempdir().expect("tempdir");
    let dirs = (0..4)
        .map(|i| common::model_dir(dir.path(), &format!("m{i}"), i + 1))
        .collect();
    let state = dir.path().join("state");
    Models {
        _dir: dir,
        dirs,
        state,
    }
}

/// What every test starts from: the keys, four models, a lab listening, root v1 signed by 2 of
/// 3 root keys.
struct Scene {
    k: Keys,
    m: Models,
    port: u16,
    lab: Lab,
    v1: Root,
    v1_doc: SignedDoc,
}

fn scene() -> Scene {
    let k = keys();
    let port = common::free_port();
    let v1 = first_root(&k);
    let v1_doc = sign_doc(&v1, &[&k.root[0], &k.root[1]]);
    Scene {
        m: models(),
        lab: lab(port),
        port,
        v1,
        v1_doc,
        k,
    }
}

#[test]
fn revoked_keys_bad_roots_and_a_fast_forward_are_refused_and_the_model_keeps_serving() {
    let Scene {
        k,
        m,
        port,
        lab,
        v1,
        v1_doc,
    } = scene();
    let node = suit(port, &m.state, &v1_doc, None);
    assert_eq!(node.status().root_version, Some(1));

    // The publish role's key signs model-1: accepted.
    let material = |roots: Vec<SignedDoc>| TrustMaterial {
        roots,
        timestamp: None,
        crl: None,
    };
    let one = bundle(
        &m.dirs[0],
        1,
        &[&k.publish[0]],
        material(vec![v1_doc.clone()]),
    );
    let first = answer(&lab, &one);
    assert_eq!(code(&first), "accepted", "{first:?}");

    // A key of another role (the timestamp key) or no role cannot sign a bundle.
    let by_timestamp_key = bundle(&m.dirs[1], 2, &[&k.timestamp], material(vec![]));
    assert_eq!(code(&answer(&lab, &by_timestamp_key)), "untrusted-key");

    // Revoking publish key 0 (v2: publish key 1 instead), signed by 2 of 3 root keys.
    let mut v2 = v1.next_version(u64::MAX);
    v2.set_role(RoleName::Publish, &[k.publish[1].public()], 1);
    let v2_doc = sign_doc(&v2, &[&k.root[1], &k.root[2]]);
    let pushed = push(&lab, material(vec![v1_doc.clone(), v2_doc.clone()]));
    assert_eq!(code(&pushed), "trust-accepted", "{pushed:?}");
    assert_eq!(node.status().root_version, Some(2));
    let revoked = bundle(&m.dirs[1], 2, &[&k.publish[0]], material(vec![]));
    let r = answer(&lab, &revoked);
    assert_eq!(code(&r), "untrusted-key", "{r:?}");
    assert_eq!(node.serving().as_deref(), Some("model-1"));

    // A root below threshold (the new root role x, y needs 2; only x signed) and a rotation
    // signed only by the new keys: both refused, the suit stays at v2.
    let (x, y) = (LabKey::from_seed([31; 32]), LabKey::from_seed([32; 32]));
    let mut v3 = v2.next_version(u64::MAX);
    v3.set_role(RoleName::Root, &[x.public(), y.public()], 2);
    let below = sign_doc(&v3, &[&k.root[0], &k.root[1], &x]);
    let r = answer(
        &lab,
        &bundle(&m.dirs[1], 3, &[&k.publish[1]], material(vec![below])),
    );
    assert_eq!(code(&r), "below-threshold", "{r:?}");
    let only_new = sign_doc(&v3, &[&x, &y]);
    let r = push(&lab, material(vec![only_new]));
    assert_eq!(code(&r), "root-not-chained", "{r:?}");
    assert_eq!(node.status().root_version, Some(2));
    assert_eq!(node.serving().as_deref(), Some("model-1"));

    // Fast-forward: whoever stole publish key 1 pushes sequence 1,000,000. It is validly
    // signed, so it is served, and the lab's next number (4) would be a rollback ...
    let forward = bundle(&m.dirs[2], 1_000_000, &[&k.publish[1]], material(vec![]));
    assert_eq!(code(&answer(&lab, &forward)), "accepted");
    let blocked = bundle(&m.dirs[3], 4, &[&k.publish[1]], material(vec![]));
    assert_eq!(code(&answer(&lab, &blocked)), "rollback");
    // ... until the lab rotates the publish key (v3, properly signed): the floor is forgotten,
    // the lab's bundle under the new key is accepted, the attacker's is refused.
    let mut v3 = v2.next_version(u64::MAX);
    v3.set_role(RoleName::Publish, &[k.publish[2].public()], 1);
    let v3_doc = sign_doc(&v3, &[&k.root[0], &k.root[2]]);
    let recovered = bundle(
        &m.dirs[3],
        5,
        &[&k.publish[2]],
        material(vec![v1_doc, v2_doc, v3_doc]),
    );
    let r = answer(&lab, &recovered);
    assert_eq!(code(&r), "accepted", "{r:?}");
    assert_eq!(node.status().root_version, Some(3));
    assert_eq!(node.status().highest_sequence, Some(5));
    let again = bundle(&m.dirs[2], 1_000_001, &[&k.publish[1]], material(vec![]));
    assert_eq!(code(&answer(&lab, &again)), "untrusted-key");
    assert_eq!(node.serving().as_deref(), Some("model-5"));
    drop(node);

    // A restarted suit resumes from its state's root (v3), not the installed v1.
    let node = suit(
        port,
        &m.state,
        &sign_doc(&v1, &[&k.root[0], &k.root[1]]),
        None,
    );
    assert_eq!(node.status().root_version, Some(3));
    assert_eq!(node.serving().as_deref(), Some("model-5"));
}

#[test]
fn a_withheld_update_makes_the_suit_stale_and_the_held_bundle_is_superseded() {
    let Scene {
        k,
        m,
        port,
        lab,
        v1_doc,
        ..
    } = scene();
    let window = Duration::from_secs(3);
    let node = suit(port, &m.state, &v1_doc, Some(window));
    let with = |counter, sequence| TrustMaterial {
        roots: vec![v1_doc.clone()],
        timestamp: Some(statement(&k, 1, counter, sequence)),
        crl: None,
    };
    let one = bundle(&m.dirs[0], 1, &[&k.publish[0]], with(1, 1));
    let r = answer(&lab, &one);
    assert_eq!(code(&r), "accepted", "{r:?}");
    let status = node.status();
    assert!(!status.stale);
    assert_eq!(status.announced_sequence, Some(1));

    // The lab publishes sequence 2, then 3, but an attacker holds both bundles back; the
    // suit sees the statements of sequence 3 and knows it is behind.
    let two = bundle(&m.dirs[1], 2, &[&k.publish[0]], with(2, 2));
    let three = bundle(&m.dirs[2], 3, &[&k.publish[0]], with(3, 3));
    let r = push(&lab, with(3, 3));
    assert_eq!(code(&r), "trust-accepted", "{r:?}");
    let status = node.status();
    assert_eq!(
        (status.announced_sequence, status.highest_sequence),
        (Some(3), Some(1))
    );
    // A replayed statement (counter 2) is refused as such.
    let r = push(&lab, with(2, 2));
    assert_eq!(code(&r), "stale-statement", "{r:?}");

    // Statements stop coming: within its window plus a margin the suit reports stale, in its
    // status and its signed acks, and keeps serving.
    let deadline = Instant::now() + window + Duration::from_secs(10);
    while !node.status().stale && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(200));
    }
    assert!(node.status().stale, "stale after the window");
    assert_eq!(node.serving().as_deref(), Some("model-1"));
    // The attacker now releases the older held bundle: below the announced 3, superseded, and
    // the ack says the suit is stale (the ack's check covers `stale`).
    let r = answer(&lab, &two);
    assert_eq!(code(&r), "superseded", "{r:?}");
    assert!(r.ack().is_some_and(|a| a.stale), "{r:?}");
    assert!(matches!(r, PublishOutcome::Rejected(_)), "authenticated");
    // The announced bundle arrives with a fresh statement: accepted and fresh again.
    let r = answer(&lab, &three);
    assert_eq!(code(&r), "accepted", "{r:?}");
    let three_fresh = bundle(&m.dirs[3], 4, &[&k.publish[0]], with(4, 4));
    let r = answer(&lab, &three_fresh);
    assert_eq!(code(&r), "accepted", "{r:?}");
    assert!(!node.status().stale);
}

#[test]
fn a_withdrawn_suit_refuses_the_root_and_the_lab_counts_none_of_its_acks() {
    let Scene {
        k,
        m,
        port,
        lab,
        v1,
        v1_doc,
    } = scene();
    let node = suit(port, &m.state, &v1_doc, None);
    let one = bundle(
        &m.dirs[0],
        1,
        &[&k.publish[0]],
        TrustMaterial {
            roots: vec![v1_doc.clone()],
            timestamp: None,
            crl: None,
        },
    );
    assert_eq!(code(&answer(&lab, &one)), "accepted");

    // v2 withdraws suit-1: the suit refuses it (it would no longer be the lab's) and stays.
    let mut v2 = v1.next_version(u64::MAX);
    assert!(v2.withdraw_suit(DEVICE));
    let v2_doc = sign_doc(&v2, &[&k.root[0], &k.root[1]]);
    let r = push(
        &lab,
        TrustMaterial {
            roots: vec![v2_doc],
            timestamp: None,
            crl: None,
        },
    );
    assert_eq!(code(&r), "root-omits-device", "{r:?}");
    assert_eq!(node.status().root_version, Some(1));
    // The lab, whose root no longer lists the suit, has no key to count its acks with: the
    // suit's own validly signed answer is never accepted.
    let keys = SuitKeys::new(DEVICE).expect("keys");
    let two = bundle(&m.dirs[1], 2, &[&k.publish[0]], TrustMaterial::default());
    let outcome = lab
        .publish(&keys, &two, v2.suit_key(DEVICE).as_ref(), ACK_TIMEOUT)
        .expect("publish");
    assert!(
        matches!(outcome, PublishOutcome::Unverified { .. }),
        "{outcome:?}"
    );
}
