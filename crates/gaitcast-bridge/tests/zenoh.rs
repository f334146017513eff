//! The bridge and a suit node over real zenoh sessions on loopback: publish → ack → serve,
//! rejections that keep the old model, rollback, late joiners, restarts.

mod common;

use std::time::Duration;

use gaitcast_bridge::bundle::{self, Bundle};
use gaitcast_bridge::net::StepMessage;
use gaitcast_bridge::node::{NodeConfig, Pace, SuitNode};
use gaitcast_bridge::{Lab, LabKey, NetConfig, PublishOutcome, SuitKeys};
use zenoh::Wait;

const ACK_TIMEOUT: Duration = Duration::from_secs(20);

fn endpoint(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

fn lab(port: u16) -> Lab {
    Lab::open(&NetConfig {
        listen: vec![endpoint(port)],
        connect: vec![],
    })
    .expect("lab session")
}

fn node(port: u16, device: &str, state: &std::path::Path, key: &LabKey) -> SuitNode {
    node_with(port, device, state, common::policy(key))
}

fn node_with(
    port: u16,
    device: &str,
    state: &std::path::Path,
    policy: gaitcast_bridge::Policy,
) -> SuitNode {
    SuitNode::start(NodeConfig {
        device: device.into(),
        net: NetConfig {
            listen: vec![],
            connect: vec![endpoint(port)],
        },
        security: Default::default(),
        policy,
        state_dir: state.to_path_buf(),
        pipeline: Default::default(),
        identity: Some(common::suit_key()),
        root: None,
        freshness_window: None,
    })
    .expect("suit node")
}

fn accepted(outcome: PublishOutcome) -> gaitcast_bridge::Ack {
    match outcome {
        PublishOutcome::Accepted(ack) => ack,
        other => panic!("expected an accepted ack, got {other:?}"),
    }
}

fn rejected(outcome: PublishOutcome) -> gaitcast_bridge::Ack {
    match outcome {
        PublishOutcome::Rejected(ack) => ack,
        other => panic!("expected a rejection, got {other:?}"),
    }
}

struct Fixture {
    dir: tempfile::TempDir,
    key: LabKey,
    a: Bundle,
    b: Bundle,
}

fn fixture() -> Fixture {
    let dir = tempfile::tempdir().expect("tempdir");
    let key = common::lab_key();
    let a = common::build(&common::model_dir(dir.path(), "a", 1), "model-a", &key);
    let b = common::build(&common::model_dir(dir.path(), "b", 2), "model-b", &key);
    Fixture { dir, key, a, b }
}

#[test]
fn publish_ack_serve_swap_and_roll_back() {
    let f = fixture();
    let port = common::free_port();
    let lab = lab(port);
    let keys = SuitKeys::new("suit-1").expect("keys");
    // Subscribed before the suit connects: the declaration travels with the connection, ahead
    // of the bundle and so of the ack the publication below waits for.
    let modes = lab
        .session()
        .declare_subscriber(keys.modes())
        .wait()
        .expect("modes");
    let suit = node(port, "suit-1", &f.dir.path().join("state"), &f.key);

    let ack = accepted(
        lab.publish(&keys, &f.a, Some(&common::suit_key().public()), ACK_TIMEOUT)
            .expect("publish a"),
    );
    assert_eq!(ack.code, "accepted");
    assert_eq!(ack.serving.as_deref(), Some("model-a"));
    assert_eq!(ack.bundle_sha256, f.a.sha256);
    assert_eq!(suit.serving().as_deref(), Some("model-a"));

    // The suit serves it: steps are classified and published on the modes key.
    let mut outputs = 0;
    let summary = suit
        .run(common::gait_samples(300, 1.0), Pace::Max, |_| outputs += 1)
        .expect("run");
    assert_eq!(summary.samples, 300);
    assert_eq!(summary.without_model, 0);
    assert_eq!(outputs, 300);
    assert!(summary.steps >= 10, "{summary:?}");
    assert!(summary.latency_p50_us > 0.0);
    let mut messages = Vec::new();
    while let Ok(Some(sample)) = modes.recv_timeout(Duration::from_millis(500)) {
        let m: StepMessage = serde_json::from_slice(&sample.payload().to_bytes()).expect("json");
        messages.push(m);
        if messages.len() as u64 == summary.steps {
            break;
        }
    }
    assert_eq!(messages.len() as u64, summary.steps);
    assert!(
        messages
            .iter()
            .all(|m| m.model_id == "model-a" && m.device == "suit-1")
    );
    assert!(
        messages
            .iter()
            .all(|m| m.t1 < m.t2 && m.t2 < m.t3 && m.probs.len() == 3)
    );

    // A second model replaces it; the same bundle again is answered without a swap.
    accepted(
        lab.publish(&keys, &f.b, Some(&common::suit_key().public()), ACK_TIMEOUT)
            .expect("publish b"),
    );
    assert_eq!(suit.serving().as_deref(), Some("model-b"));
    let again = accepted(
        lab.publish(&keys, &f.b, Some(&common::suit_key().public()), ACK_TIMEOUT)
            .expect("again"),
    );
    assert_eq!(again.code, "already-serving");

    // Rolling back is publishing the previous model again.
    let back = common::build(&f.dir.path().join("a"), "model-a", &f.key);
    accepted(
        lab.publish(
            &keys,
            &back,
            Some(&common::suit_key().public()),
            ACK_TIMEOUT,
        )
        .expect("rollback"),
    );
    assert_eq!(suit.serving().as_deref(), Some("model-a"));

    // The lab sees the suit's status.
    let status = lab.suit_status(Duration::from_secs(3)).expect("status");
    let mine = status
        .iter()
        .find(|s| s.device == "suit-1")
        .expect("suit-1 answers");
    assert_eq!(mine.model_id.as_deref(), Some("model-a"));
    assert_eq!(mine.accepted, 3);
    assert_eq!(mine.rejected, 0);
}

#[test]
fn every_bad_bundle_is_rejected_and_the_old_model_keeps_serving() {
    let f = fixture();
    let port = common::free_port();
    let lab = lab(port);
    let mut policy = common::policy(&f.key);
    policy.max_bytes = f.a.bytes.len() + 4096;
    let suit = node_with(port, "suit-2", &f.dir.path().join("state"), policy);
    let keys = SuitKeys::new("suit-2").expect("keys");
    accepted(
        lab.publish(&keys, &f.a, Some(&common::suit_key().public()), ACK_TIMEOUT)
            .expect("publish a"),
    );

    let send = |bytes: &[u8]| {
        rejected(
            lab.publish_bytes(
                &keys,
                bytes,
                &bundle::sha256_hex(bytes),
                Some(&common::suit_key().public()),
                ACK_TIMEOUT,
            )
            .expect("publish"),
        )
    };
    let mut altered = f.b.bytes.clone();
    let at = altered.len() - 100;
    altered[at] ^= 0x40;
    let stranger = LabKey::from_seed([3; 32]);
    let foreign = common::build(&f.dir.path().join("b"), "model-b", &stranger);
    let mut forged = common::resign(&f.b.bytes, &stranger, |_| {});
    forged = common::resign(&forged, &f.key, |_| {}); // validly signed by the lab …
    let (mut header, payload) = common::split(&forged);
    header["signatures"][0]["signature"] = serde_json::Value::String(hex::encode([7u8; 64])); // … then not
    let header = serde_json::to_vec(&header).expect("header");
    let mut bad_sig = bundle::MAGIC.to_vec();
    bad_sig.extend_from_slice(&(header.len() as u32).to_le_bytes());
    bad_sig.extend_from_slice(&header);
    bad_sig.extend_from_slice(&payload);
    let wrong_contract = common::resign(&f.b.bytes, &f.key, |m| m["rate_hz"] = 100.0.into());
    let oversized = vec![0u8; f.a.bytes.len() + 8192];
    let truncated = f.b.bytes[..f.b.bytes.len() / 2].to_vec();

    for (bytes, code) in [
        (&altered, "hash-mismatch"),
        (&foreign.bytes, "untrusted-key"),
        (&bad_sig, "bad-signature"),
        (&wrong_contract, "contract"),
        (&oversized, "oversized"),
        (&truncated, "truncated"),
    ] {
        let ack = send(bytes);
        assert_eq!(ack.code, code, "{}", ack.reason);
        assert!(!ack.reason.is_empty());
        assert_eq!(ack.serving.as_deref(), Some("model-a"), "{code}");
        assert_eq!(suit.serving().as_deref(), Some("model-a"), "{code}");
    }
    assert_eq!(suit.status().rejected, 6);
    // The old model still runs.
    let summary = suit
        .run(common::gait_samples(120, 1.0), Pace::Max, |_| {})
        .expect("run");
    assert_eq!(summary.without_model, 0);
}

#[test]
fn a_suit_that_joins_late_receives_its_current_model() {
    let f = fixture();
    let keys = SuitKeys::new("suit-3").expect("keys");

    // The lab only serves the bundle (no put): the joining suit asks for it.
    let port = common::free_port();
    let lab1 = lab(port);
    let _serving = lab1.serve_one(&keys, f.a.bytes.clone()).expect("serve");
    let suit = node(port, "suit-3", &f.dir.path().join("s1"), &f.key);
    assert!(
        suit.wait_for_model("model-a", ACK_TIMEOUT),
        "{:?}",
        suit.status()
    );
    drop(suit);

    // A publication started before the suit exists completes once it joins.
    let port = common::free_port();
    let lab2 = lab(port);
    let state = f.dir.path().join("s2");
    let key = f.key.clone();
    let joiner = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(1500));
        let suit = node(port, "suit-3", &state, &key);
        assert!(suit.wait_for_model("model-b", ACK_TIMEOUT));
        suit
    });
    accepted(
        lab2.publish(&keys, &f.b, Some(&common::suit_key().public()), ACK_TIMEOUT)
            .expect("publish"),
    );
    let suit = joiner.join().expect("joiner");
    assert_eq!(suit.serving().as_deref(), Some("model-b"));
    drop(suit);

    // A suit up before any lab keeps asking: a lab that then only serves (no put) reaches it.
    let port = common::free_port();
    let suit = node(port, "suit-3", &f.dir.path().join("s3"), &f.key);
    std::thread::sleep(Duration::from_millis(1200));
    assert_eq!(suit.serving(), None);
    let lab3 = lab(port);
    let _serving = lab3.serve_one(&keys, f.a.bytes.clone()).expect("serve");
    assert!(
        suit.wait_for_model("model-a", ACK_TIMEOUT),
        "{:?}",
        suit.status()
    );
}

#[test]
fn a_suit_that_starts_before_the_lab_connects_when_it_comes_up() {
    let f = fixture();
    let port = common::free_port();
    let suit = node(port, "suit-4", &f.dir.path().join("state"), &f.key);
    assert_eq!(suit.serving(), None);
    std::thread::sleep(Duration::from_millis(500));
    let lab = lab(port);
    let keys = SuitKeys::new("suit-4").expect("keys");
    accepted(
        lab.publish(&keys, &f.a, Some(&common::suit_key().public()), ACK_TIMEOUT)
            .expect("publish"),
    );
    assert_eq!(suit.serving().as_deref(), Some("model-a"));
}

/// A suit `device` that accepted bundle `a` from a lab, then both stopped: its state folder.
fn installed_then_stopped(f: &Fixture, device: &str) -> std::path::PathBuf {
    let port = common::free_port();
    let lab = lab(port);
    let state = f.dir.path().join("state");
    let suit = node(port, device, &state, &f.key);
    let keys = SuitKeys::new(device).expect("keys");
    accepted(
        lab.publish(&keys, &f.a, Some(&common::suit_key().public()), ACK_TIMEOUT)
            .expect("publish"),
    );
    assert_eq!(suit.serving().as_deref(), Some("model-a"));
    state
}

#[test]
fn a_restarted_suit_serves_its_last_model_and_reverifies_it() {
    let f = fixture();
    let state = installed_then_stopped(&f, "suit-5");
    // No lab now: the model comes from the state folder.
    let port = common::free_port();
    let suit = node(port, "suit-5", &state, &f.key);
    assert_eq!(suit.serving().as_deref(), Some("model-a"));
    drop(suit);
    // A suit that no longer trusts the key refuses the persisted model.
    let suit = node(port, "suit-5", &state, &LabKey::from_seed([5; 32]));
    assert_eq!(suit.serving(), None);
}

#[test]
fn a_pointer_that_leaves_the_models_folder_is_not_followed() {
    let f = fixture();
    let state = installed_then_stopped(&f, "suit-7");
    // The installed layout: current.json names models/<sha16>, which holds the bundle bytes.
    let pointer: serde_json::Value =
        serde_json::from_slice(&std::fs::read(state.join("current.json")).expect("pointer"))
            .expect("json");
    let folder = format!("models/{}", &f.a.sha256[..16]);
    assert_eq!(pointer["folder"], folder.as_str());
    assert_eq!(
        std::fs::read(state.join(&folder).join("bundle")).expect("bundle"),
        f.a.bytes
    );
    // A valid bundle outside models/, and a pointer to it: the suit does not follow it.
    let outside = f.dir.path().join("outside");
    std::fs::create_dir_all(&outside).expect("mkdir");
    std::fs::write(outside.join("bundle"), &f.a.bytes).expect("write");
    let mut moved = pointer.clone();
    moved["folder"] = serde_json::Value::String("../outside".into());
    std::fs::write(state.join("current.json"), moved.to_string()).expect("write");
    let suit = node(common::free_port(), "suit-7", &state, &f.key);
    assert_eq!(suit.serving(), None);
    drop(suit);
    // The same pointer restored to models/<sha16> is followed again.
    std::fs::write(state.join("current.json"), pointer.to_string()).expect("write");
    let suit = node(common::free_port(), "suit-7", &state, &f.key);
    assert_eq!(suit.serving().as_deref(), Some("model-a"));
}

#[test]
fn a_suit_runs_on_imu_samples_from_its_zenoh_key() {
    let f = fixture();
    let port = common::free_port();
    let lab = lab(port);
    let suit = node(port, "suit-6", &f.dir.path().join("state"), &f.key);
    let keys = SuitKeys::new("suit-6").expect("keys");
    // The suit subscribes to its IMU key first: the declaration goes out before the ack, so
    // once the publication is acknowledged the lab knows the subscriber.
    let samples = suit.imu_samples(Duration::from_secs(3)).expect("imu");
    accepted(
        lab.publish(&keys, &f.a, Some(&common::suit_key().public()), ACK_TIMEOUT)
            .expect("publish"),
    );
    let sender = {
        let session = lab.session().clone();
        let key = keys.imu();
        std::thread::spawn(move || {
            for s in common::gait_samples(240, 1.0) {
                let mut values = std::collections::BTreeMap::new();
                values.insert("left_thigh_angle".to_string(), s.left.angle_deg);
                values.insert("right_thigh_angle".to_string(), s.right.angle_deg);
                values.insert(
                    "left_thigh_velocity".to_string(),
                    s.left.velocity_dps.unwrap_or(0.0),
                );
                values.insert(
                    "right_thigh_velocity".to_string(),
                    s.right.velocity_dps.unwrap_or(0.0),
                );
                let msg = gaitcast_bridge::net::ImuMessage { values };
                session
                    .put(&key, serde_json::to_vec(&msg).expect("json"))
                    .wait()
                    .expect("put");
            }
            // A message without a contract feature is skipped, not fatal.
            session
                .put(&key, b"{\"values\":{}}".to_vec())
                .wait()
                .expect("put");
        })
    };
    let summary = suit.run(samples, Pace::Max, |_| {}).expect("run");
    sender.join().expect("sender");
    assert_eq!(summary.samples, 240, "{summary:?}");
    assert!(summary.steps >= 6, "{summary:?}");
}

#[test]
fn a_forged_ack_that_arrives_first_neither_counts_nor_hides_the_suits_own() {
    let f = fixture();
    let port = common::free_port();
    let keys = SuitKeys::new("suit-1").expect("keys");
    let enrolled = common::suit_key().public();
    let publisher = {
        let (keys, bundle) = (keys.clone(), f.a.clone());
        std::thread::spawn(move || lab(port).publish(&keys, &bundle, Some(&enrolled), ACK_TIMEOUT))
    };
    // The attacker answers first, with the suit's real key id and a signature of its own
    // key over the right claim; only then does the suit join.
    let attacker = Lab::open(&NetConfig {
        listen: vec![],
        connect: vec![endpoint(port)],
    })
    .expect("attacker");
    let bytes = attacker
        .receive_one(&keys.model(), ACK_TIMEOUT)
        .expect("receive")
        .expect("the bundle reached the attacker");
    let mut forged = gaitcast_bridge::Ack {
        device: "suit-1".into(),
        bundle_sha256: bundle::sha256_hex(&bytes),
        model_id: Some("model-a".into()),
        accepted: true,
        code: "accepted".into(),
        reason: "forged".into(),
        serving: Some("model-a".into()),
        at: String::new(),
        sequence: Some(f.a.manifest.sequence),
        key_id: None,
        signature: None,
        root_version: None,
        stale: false,
    };
    forged.sign(&LabKey::from_seed([13; 32]));
    forged.key_id = Some(LabKey::id(&common::suit_key()));
    for _ in 0..3 {
        attacker
            .put_raw(&keys.ack(), serde_json::to_vec(&forged).expect("json"))
            .expect("put");
        std::thread::sleep(Duration::from_millis(100));
    }
    let suit = node(port, "suit-1", &f.dir.path().join("state"), &f.key);
    let ack = accepted(publisher.join().expect("publisher").expect("publish"));
    assert!(!ack.reason.contains("forged"), "{}", ack.reason);
    assert_eq!(ack.key_id, Some(common::suit_key().id()));
    assert!(suit.wait_for_model("model-a", ACK_TIMEOUT));
}
