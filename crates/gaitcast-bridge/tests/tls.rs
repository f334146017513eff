//! The suit link over zenoh's TLS transport with mutual authentication and access control
//! on real zenoh sessions on loopback with certificates made by
//! `gaitcast_bundle::tls` (the code behind `gaitcast keys tls-ca` / `tls-cert`):
//!
//! - publish over mutual TLS is accepted, steps and a signed status reach the lab;
//! - a client without a certificate, or with one from another CA (even under the suit's own
//!   common name), cannot connect: it receives nothing, its forged acks never reach the lab,
//!   the suit keeps serving and counts nothing;
//! - a revoked certificate (named by the CA's revocation list) and an expired one complete no
//!   handshake, while the suit whose certificate stands keeps its link;
//! - a suit's certificate cannot publish on another suit's ack key (the lab's access control
//!   drops it: the lab times out instead of even seeing an unverified ack), cannot receive
//!   another suit's model, and cannot put a model on a suit (the suit's access control), while
//!   the lab's certificate can.

mod common;

use std::path::Path;
use std::time::{Duration, Instant};

use gaitcast_bridge::bundle::Bundle;
use gaitcast_bridge::node::{NodeConfig, Pace, SuitNode};
use gaitcast_bridge::tls::{self, Holder};
use gaitcast_bridge::{
    Access, Ack, Lab, LabKey, NetConfig, PublishOutcome, Security, SuitKeys, TlsIdentity,
};
use zenoh::Wait;

const ACK_TIMEOUT: Duration = Duration::from_secs(20);
/// How long a status query waits for the suits' replies: it ends as soon as every suit has
/// answered, so only a missing answer costs the whole wait (3 s was once too short for a TLS
/// reply while the rest of the test suite loaded both cores).
const STATUS_TIMEOUT: Duration = Duration::from_secs(15);
/// How long an attacker is given to get anything through.
const ATTACK_WINDOW: Duration = Duration::from_secs(4);

fn tls_endpoint(port: u16) -> String {
    format!("tls/127.0.0.1:{port}")
}

/// The lab's CA under `<dir>/tls` with certificates for the lab, suit-1 and suit-2, and
/// another CA under `<dir>/other` that signed a certificate named like suit-1's.
struct Pki {
    real: std::path::PathBuf,
    other: std::path::PathBuf,
}

fn pki(dir: &Path) -> Pki {
    let real = dir.join("tls");
    tls::create_ca(&real, 2).expect("ca");
    for holder in [
        Holder::Lab,
        Holder::Suit(gaitcast_bridge::DeviceName::new("suit-1").expect("device")),
        Holder::Suit(gaitcast_bridge::DeviceName::new("suit-2").expect("device")),
    ] {
        tls::issue(&real, &holder, &[], 2).expect("certificate");
    }
    let other = dir.join("other");
    tls::create_ca(&other, 2).expect("other ca");
    tls::issue(
        &other,
        &Holder::Suit(gaitcast_bridge::DeviceName::new("suit-1").expect("device")),
        &[],
        2,
    )
    .expect("foreign certificate");
    Pki { real, other }
}

impl Pki {
    fn lab(&self, suits: &[&str]) -> Security {
        Security::tls(
            TlsIdentity::lab(&self.real),
            Access::Lab {
                suits: suits.iter().map(|s| s.to_string()).collect(),
            },
        )
    }

    fn suit(&self, device: &str) -> Security {
        Security::tls(
            TlsIdentity::suit(&self.real, &dev(device)),
            Access::Suit {
                device: device.into(),
            },
        )
    }
}

fn listen(port: u16) -> NetConfig {
    NetConfig {
        listen: vec![tls_endpoint(port)],
        connect: vec![],
    }
}

fn connect(port: u16) -> NetConfig {
    NetConfig {
        listen: vec![],
        connect: vec![tls_endpoint(port)],
    }
}

fn node(net: NetConfig, security: Security, device: &str, state: &Path) -> SuitNode {
    SuitNode::start(NodeConfig {
        device: device.into(),
        net,
        security,
        policy: common::policy(&common::lab_key()),
        state_dir: state.to_path_buf(),
        pipeline: Default::default(),
        identity: Some(common::suit_key()),
        root: None,
        freshness_window: None,
    })
    .expect("suit node")
}

fn bundles(dir: &Path) -> (Bundle, Bundle) {
    let key = common::lab_key();
    let a = common::build(&common::model_dir(dir, "a", 1), "model-a", &key);
    let b = common::build(&common::model_dir(dir, "b", 2), "model-b", &key);
    (a, b)
}

/// A hand-written accepted ack for `bundle` at `device`, signed by a key that is not the
/// suit's.
fn forged_ack(device: &str, bundle: &Bundle) -> Vec<u8> {
    let mut ack = Ack {
        device: device.into(),
        bundle_sha256: bundle.sha256.clone(),
        model_id: Some(bundle.manifest.model_id.clone()),
        accepted: true,
        code: "accepted".into(),
        reason: "forged".into(),
        serving: Some(bundle.manifest.model_id.clone()),
        at: String::new(),
        sequence: Some(bundle.manifest.sequence),
        key_id: None,
        signature: None,
        root_version: None,
        stale: false,
    };
    ack.sign(&LabKey::from_seed([99; 32]));
    serde_json::to_vec(&ack).expect("json")
}

/// A raw zenoh session connecting to `port` over TLS, trusting the lab's CA, with no client
/// certificate at all: what a stranger with the CA certificate (it is not secret) can do.
fn no_certificate_client(ca: &Path, port: u16) -> zenoh::Session {
    let mut config = zenoh::Config::default();
    let ca = serde_json::to_string(&ca.display().to_string()).expect("json");
    for (key, value) in [
        ("mode", "\"peer\"".to_string()),
        ("scouting/multicast/enabled", "false".into()),
        ("scouting/gossip/enabled", "false".into()),
        ("connect/endpoints", format!("[\"{}\"]", tls_endpoint(port))),
        ("connect/timeout_ms", "500".into()),
        ("connect/exit_on_failure", "false".into()),
        ("transport/link/tls/root_ca_certificate", ca),
        ("transport/link/tls/enable_mtls", "false".into()),
    ] {
        config.insert_json5(key, &value).expect(key);
    }
    zenoh::open(config).wait().expect("stranger session")
}

#[test]
fn publish_over_mutual_tls_is_accepted_with_steps_and_a_signed_status() {
    let dir = tempfile::tempdir().expect("tempdir");
    let pki = pki(dir.path());
    let (a, _) = bundles(dir.path());
    let port = common::free_port();
    let lab = Lab::open_with(&listen(port), &pki.lab(&["suit-1"])).expect("lab");
    let keys = SuitKeys::new("suit-1").expect("keys");
    let modes = lab
        .session()
        .declare_subscriber(keys.modes())
        .wait()
        .expect("modes");
    let suit = node(
        connect(port),
        pki.suit("suit-1"),
        "suit-1",
        &dir.path().join("state"),
    );
    let outcome = lab
        .publish(&keys, &a, Some(&common::suit_key().public()), ACK_TIMEOUT)
        .expect("publish");
    let PublishOutcome::Accepted(ack) = outcome else {
        panic!("expected accepted over TLS, got {outcome:?}");
    };
    assert_eq!(ack.key_id, Some(common::suit_key().id()));
    assert_eq!(suit.serving().as_deref(), Some("model-a"));

    // Steps go out on the suit's modes key, which the lab's access control lets through.
    let summary = suit
        .run(common::gait_samples(300, 1.0), Pace::Max, |_| {})
        .expect("run");
    assert!(summary.steps >= 5, "{summary:?}");
    let step = modes
        .recv_timeout(Duration::from_secs(5))
        .expect("receive")
        .expect("a step reached the lab over TLS");
    let step: gaitcast_bridge::net::StepMessage =
        serde_json::from_slice(&step.payload().to_bytes()).expect("json");
    assert_eq!(step.device, "suit-1");

    // The status is signed over the lab's fresh nonce: authenticated under the suit's key,
    // not under another one.
    let enrolled = |d: &str| (d == "suit-1").then(|| common::suit_key().public());
    let live = lab
        .suit_status_verified(STATUS_TIMEOUT, &enrolled)
        .expect("status");
    let (status, check) = live
        .iter()
        .find(|(s, _)| s.device == "suit-1")
        .expect("suit-1 answers");
    assert_eq!(check, &Ok(()), "{status:?}");
    assert_eq!(status.model_id.as_deref(), Some("model-a"));
    assert_eq!(status.accepted, 1);
    let nonce = status.nonce.clone().expect("a nonce");
    assert_eq!(nonce.len(), 32);
    let foreign = |_: &str| Some(LabKey::from_seed([5; 32]).public());
    let live = lab
        .suit_status_verified(STATUS_TIMEOUT, &foreign)
        .expect("status");
    assert!(live.iter().all(|(_, c)| c.is_err()), "{live:?}");
    // A captured answer replayed to a later query does not pass: its nonce is the old one.
    let replay = gaitcast_bridge::check_status(
        status,
        "00000000000000000000000000000000",
        Some(&common::suit_key().public()),
    );
    assert!(
        replay.expect_err("replayed").contains("another query"),
        "replay"
    );
}

#[test]
fn clients_without_a_certificate_or_from_another_ca_get_nothing_in_and_nothing_out() {
    let dir = tempfile::tempdir().expect("tempdir");
    let pki = pki(dir.path());
    let (a, b) = bundles(dir.path());
    let port = common::free_port();
    let lab = Lab::open_with(&listen(port), &pki.lab(&["suit-1", "suit-9"])).expect("lab");
    let keys = SuitKeys::new("suit-1").expect("keys");
    let suit = node(
        connect(port),
        pki.suit("suit-1"),
        "suit-1",
        &dir.path().join("state"),
    );
    let enrolled = common::suit_key().public();
    assert!(matches!(
        lab.publish(&keys, &a, Some(&enrolled), ACK_TIMEOUT)
            .expect("publish"),
        PublishOutcome::Accepted(_)
    ));

    // Two attackers: no client certificate at all, and a certificate named like suit-1's
    // signed by another CA (trusting the lab's CA, so only its own certificate is wrong).
    let stranger = no_certificate_client(&pki.real.join("ca.crt"), port);
    let impostor_identity = TlsIdentity {
        ca: pki.real.join("ca.crt"),
        cert: pki.other.join("suits/suit-1.crt"),
        key: pki.other.join("suits/suit-1.key"),
    };
    let impostor = Lab::open_with(
        &connect(port),
        &Security {
            tls: Some(impostor_identity),
            access: None,
            insecure_plain_tcp: false,
            crl: None,
        },
    )
    .expect("impostor session (it retries in the background)");

    // The lab publishes B to suit-9 (nobody answers) while both listen for it and put
    // forged acks for it, and B itself on suit-1's model key. A session with the lab's own
    // certificate, connected the same way, is the witness that B is there to be received.
    let target = SuitKeys::new("suit-9").expect("keys");
    let witness = Lab::open_with(&connect(port), &pki.lab(&["suit-9"])).expect("witness");
    let stranger_sub = stranger
        .declare_subscriber(target.model())
        .wait()
        .expect("subscribe");
    let impostor_sub = impostor
        .session()
        .declare_subscriber(target.model())
        .wait()
        .expect("subscribe");
    let publisher = {
        let (target, b) = (target.clone(), b.clone());
        std::thread::spawn(move || {
            lab.publish(&target, &b, Some(&enrolled), ATTACK_WINDOW)
                .expect("publish")
        })
    };
    let witnessed = {
        let key = target.model();
        std::thread::spawn(move || witness.receive_one(&key, ATTACK_WINDOW).expect("receive"))
    };
    let deadline = Instant::now() + ATTACK_WINDOW;
    while Instant::now() < deadline {
        let _ = stranger.put(target.ack(), forged_ack("suit-9", &b)).wait();
        let _ = stranger.put(keys.model(), b.bytes.clone()).wait();
        let _ = impostor.put_raw(&target.ack(), forged_ack("suit-9", &b));
        let _ = impostor.put_raw(&keys.model(), b.bytes.clone());
        std::thread::sleep(Duration::from_millis(200));
    }
    assert_eq!(
        witnessed.join().expect("witness").as_deref(),
        Some(&b.bytes[..]),
        "the lab's own certificate receives the publication"
    );
    assert!(
        stranger_sub.try_recv().expect("receive").is_none(),
        "a client without a certificate received the bundle"
    );
    assert!(
        impostor_sub.try_recv().expect("receive").is_none(),
        "a certificate of another CA received the bundle"
    );
    // No forged ack reached the lab, not even as an unverified one.
    let outcome = publisher.join().expect("publisher");
    assert_eq!(outcome, PublishOutcome::Timeout, "{outcome:?}");
    // The suit never saw B: it serves A, accepted one bundle and rejected none.
    let status = suit.status();
    assert_eq!(status.model_id.as_deref(), Some("model-a"));
    assert_eq!((status.accepted, status.rejected), (1, 0), "{status:?}");
}

#[test]
fn a_suit_certificate_cannot_speak_for_another_suit_and_only_the_lab_puts_models() {
    let dir = tempfile::tempdir().expect("tempdir");
    let pki = pki(dir.path());
    let (a, _) = bundles(dir.path());
    let enrolled = common::suit_key().public();

    // At the lab: suit-2's certificate, on a session without access control of its own.
    let port = common::free_port();
    let lab = Lab::open_with(&listen(port), &pki.lab(&["suit-1", "suit-2"])).expect("lab");
    let suit2 = Lab::open_with(
        &connect(port),
        &Security {
            tls: Some(TlsIdentity::suit(&pki.real, &dev("suit-2"))),
            access: None,
            insecure_plain_tcp: false,
            crl: None,
        },
    )
    .expect("suit-2's session");
    let (one, two) = (
        SuitKeys::new("suit-1").expect("keys"),
        SuitKeys::new("suit-2").expect("keys"),
    );
    // First, what it may do: its own ack reaches the lab (so it is connected).
    let own = lab
        .session()
        .declare_subscriber(two.ack())
        .wait()
        .expect("subscribe");
    let deadline = Instant::now() + ACK_TIMEOUT;
    let mut heard = false;
    while !heard && Instant::now() < deadline {
        suit2
            .put_raw(&two.ack(), b"{}".to_vec())
            .expect("put own ack");
        heard = own
            .recv_timeout(Duration::from_millis(200))
            .expect("receive")
            .is_some();
    }
    assert!(heard, "suit-2's own ack never reached the lab over TLS");

    // Then what it may not: the lab publishes A to suit-1 (absent); suit-2 asks for it and
    // answers for suit-1 with forged acks.
    let publisher = {
        let (one, a) = (one.clone(), a.clone());
        std::thread::spawn(move || {
            lab.publish(&one, &a, Some(&enrolled), ATTACK_WINDOW)
                .expect("publish")
        })
    };
    let stolen = {
        let suit2_session = suit2.session().clone();
        let key = one.model();
        std::thread::spawn(move || {
            let sub = suit2_session
                .declare_subscriber(&key)
                .wait()
                .expect("subscribe");
            sub.recv_timeout(ATTACK_WINDOW).expect("receive").is_some()
        })
    };
    let deadline = Instant::now() + ATTACK_WINDOW;
    while Instant::now() < deadline {
        suit2
            .put_raw(&one.ack(), forged_ack("suit-1", &a))
            .expect("put forged ack");
        std::thread::sleep(Duration::from_millis(200));
    }
    assert!(
        !stolen.join().expect("thief"),
        "suit-2 received suit-1's model"
    );
    // Dropped by the lab's access control before the lab's code saw it: a timeout, not an
    // unverified ack.
    let outcome = publisher.join().expect("publisher");
    assert_eq!(outcome, PublishOutcome::Timeout, "{outcome:?}");

    // At a suit that listens: suit-2's certificate puts a valid bundle on suit-1's model key
    // (the suit's access control drops it), then the lab's certificate publishes the same.
    let port = common::free_port();
    let suit = node(
        listen(port),
        pki.suit("suit-1"),
        "suit-1",
        &dir.path().join("state"),
    );
    let attacker = Lab::open_with(
        &connect(port),
        &Security {
            tls: Some(TlsIdentity::suit(&pki.real, &dev("suit-2"))),
            access: None,
            insecure_plain_tcp: false,
            crl: None,
        },
    )
    .expect("suit-2 at suit-1");
    let deadline = Instant::now() + ATTACK_WINDOW;
    while Instant::now() < deadline {
        attacker
            .put_model(&one, a.bytes.clone())
            .expect("put model");
        std::thread::sleep(Duration::from_millis(200));
    }
    let status = suit.status();
    assert_eq!(status.model_id, None, "suit-2 installed a model on suit-1");
    assert_eq!((status.accepted, status.rejected), (0, 0), "{status:?}");
    let lab = Lab::open_with(&connect(port), &pki.lab(&["suit-1"])).expect("lab at suit-1");
    let outcome = lab
        .publish(&one, &a, Some(&enrolled), ACK_TIMEOUT)
        .expect("publish");
    assert!(
        matches!(outcome, PublishOutcome::Accepted(_)),
        "{outcome:?}"
    );
    assert_eq!(suit.serving().as_deref(), Some("model-a"));
}

#[test]
fn a_session_refuses_a_certificate_that_is_not_its_role() {
    let dir = tempfile::tempdir().expect("tempdir");
    let pki = pki(dir.path());
    // The lab's session with suit-1's certificate: the suits' rules would not match it.
    let wrong = Security::tls(
        TlsIdentity::suit(&pki.real, &dev("suit-1")),
        Access::Lab {
            suits: vec!["suit-1".into()],
        },
    );
    let e = Lab::open_with(&listen(common::free_port()), &wrong)
        .err()
        .expect("refused");
    assert!(e.to_string().contains("gaitcast-suit-suit-1"), "{e}");
    // A missing certificate file is named.
    let missing = Security::tls(
        TlsIdentity::suit(&pki.real, &dev("suit-7")),
        Access::Suit {
            device: "suit-7".into(),
        },
    );
    let e = Lab::open_with(&connect(common::free_port()), &missing)
        .err()
        .expect("refused");
    assert!(e.to_string().contains("suit-7.crt"), "{e}");
}

#[test]
fn revoked_and_expired_certificates_are_refused_at_the_handshake_and_the_model_keeps_serving() {
    let dir = tempfile::tempdir().expect("tempdir");
    let pki = pki(dir.path());
    // suit-3's certificate expired an hour ago.
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .expect("clock")
        .as_secs() as i64;
    tls::issue_between(
        &pki.real,
        &Holder::Suit(dev("suit-3")),
        &[],
        now - 7200,
        now - 3600,
    )
    .expect("expired certificate");
    let (a, b) = bundles(dir.path());
    let port = common::free_port();
    let suits = ["suit-1", "suit-2", "suit-3"];
    let enrolled = Some(common::suit_key().public());
    let publish = |lab: &Lab, device: &str, bundle: &Bundle, timeout| {
        let keys = SuitKeys::new(device).expect("keys");
        lab.publish(&keys, bundle, enrolled.as_ref(), timeout)
            .expect("publish")
    };
    let lab = Lab::open_with(&listen(port), &pki.lab(&suits)).expect("lab");
    let one = node(
        connect(port),
        pki.suit("suit-1"),
        "suit-1",
        &dir.path().join("s1"),
    );
    let two = node(
        connect(port),
        pki.suit("suit-2"),
        "suit-2",
        &dir.path().join("s2"),
    );
    for device in ["suit-1", "suit-2"] {
        let outcome = publish(&lab, device, &a, ACK_TIMEOUT);
        assert_eq!(outcome.name(), "accepted", "{device}: {outcome:?}");
    }
    // The expired certificate never completes a handshake.
    let three = node(
        connect(port),
        pki.suit("suit-3"),
        "suit-3",
        &dir.path().join("s3"),
    );
    let outcome = publish(&lab, "suit-3", &a, ATTACK_WINDOW);
    assert_eq!(outcome, PublishOutcome::Timeout, "expired");
    assert_eq!(three.status().rejected + three.status().accepted, 0);

    // suit-2's certificate is revoked: the CA's list names it, and the lab's next session
    // checks it at every handshake. suit-2 reconnects and is refused; suit-1 is not.
    let revoked = gaitcast_bridge::crl::revoke(
        &pki.real,
        &TlsIdentity::suit(&pki.real, &dev("suit-2")).cert,
    )
    .expect("revoke");
    assert_eq!(revoked.count, 1);
    drop(lab);
    let lab = Lab::open_with(&listen(port), &pki.lab(&suits)).expect("lab again");
    let outcome = publish(&lab, "suit-1", &b, ACK_TIMEOUT);
    assert_eq!(
        outcome.name(),
        "accepted",
        "suit-1 after the revocation: {outcome:?}"
    );
    let outcome = publish(&lab, "suit-2", &b, ATTACK_WINDOW);
    assert_eq!(outcome, PublishOutcome::Timeout, "revoked");
    // Nothing lost: the revoked suit still serves what it had.
    assert_eq!(two.serving().as_deref(), Some("model-a"));
    assert_eq!(one.serving().as_deref(), Some("model-b"));
}

#[test]
fn a_suit_keeps_the_revocation_list_the_lab_sends_and_refuses_the_revoked_lab_certificate() {
    use gaitcast_bridge::trust::{RoleKeys, Root, TrustMaterial, sign_doc};
    let dir = tempfile::tempdir().expect("tempdir");
    let pki = pki(dir.path());
    let (a, b) = bundles(dir.path());
    // A root whose publish role is the tests' lab key, listing suit-1.
    let root_key = LabKey::from_seed([61; 32]);
    let role = |k: &LabKey| RoleKeys {
        keys: vec![k.public()],
        threshold: 1,
    };
    let mut root = Root::first_version(
        &role(&root_key),
        &role(&common::lab_key()),
        &role(&LabKey::from_seed([62; 32])),
        u64::MAX,
    );
    root.enroll_suit("suit-1", &common::suit_key().public());
    let v1 = sign_doc(&root, &[&root_key]);
    let state = dir.path().join("state");
    let port = common::free_port();
    let lab = Lab::open_with(&listen(port), &pki.lab(&["suit-1"])).expect("lab");
    let suit = SuitNode::start(NodeConfig {
        device: "suit-1".into(),
        net: connect(port),
        security: pki.suit("suit-1"),
        policy: common::policy(&LabKey::from_seed([63; 32])),
        state_dir: state.clone(),
        pipeline: Default::default(),
        identity: Some(common::suit_key()),
        root: Some(v1.clone()),
        freshness_window: None,
    })
    .expect("suit node");
    let keys = SuitKeys::new("suit-1").expect("keys");
    let enrolled = Some(common::suit_key().public());
    let outcome = lab
        .publish(&keys, &a, enrolled.as_ref(), ACK_TIMEOUT)
        .expect("publish a");
    assert_eq!(outcome.name(), "accepted", "{outcome:?}");

    // The lab's certificate is stolen: kept aside by the thief, revoked by the CA, and the new
    // list reaches the suit in a trust message.
    let lab_identity = TlsIdentity::lab(&pki.real);
    let stolen = dir.path().join("stolen");
    std::fs::create_dir_all(&stolen).expect("dir");
    for (from, to) in [
        (&lab_identity.ca, "ca.crt"),
        (&lab_identity.cert, "lab.crt"),
        (&lab_identity.key, "lab.key"),
    ] {
        std::fs::copy(from, stolen.join(to)).expect("copy");
    }
    let revoked = gaitcast_bridge::crl::revoke(&pki.real, &lab_identity.cert).expect("revoke");
    let pem = std::fs::read_to_string(&revoked.crl).expect("crl");
    let material = TrustMaterial {
        roots: vec![v1],
        timestamp: None,
        crl: Some(pem.clone()),
    };
    let outcome = lab
        .push_trust(&keys, &material, enrolled.as_ref(), ACK_TIMEOUT)
        .expect("push");
    assert_eq!(outcome.name(), "accepted", "{outcome:?}");
    let kept = std::fs::read_to_string(gaitcast_layout::SuitLayout::new(&state).crl())
        .expect("the suit's list");
    assert_eq!(kept, pem, "the suit keeps the CA's new list");
    drop(lab);

    // The thief listens with the revoked certificate: the suit's next connection checks its
    // list and refuses it, and b never arrives.
    let thief = Lab::open_with(
        &listen(port),
        &Security::tls(
            TlsIdentity::lab(&stolen),
            Access::Lab {
                suits: vec!["suit-1".into()],
            },
        ),
    )
    .expect("thief");
    let outcome = thief
        .publish(&keys, &b, enrolled.as_ref(), ATTACK_WINDOW)
        .expect("publish b");
    assert_eq!(
        outcome,
        PublishOutcome::Timeout,
        "the revoked lab certificate"
    );
    assert_eq!(suit.serving().as_deref(), Some("model-a"));
    drop(thief);

    // The lab with a new certificate: the suit connects and takes b.
    std::fs::remove_file(&lab_identity.cert).expect("remove");
    std::fs::remove_file(&lab_identity.key).expect("remove");
    tls::issue(&pki.real, &Holder::Lab, &[], 2).expect("a new lab certificate");
    let lab = Lab::open_with(&listen(port), &pki.lab(&["suit-1"])).expect("lab again");
    let outcome = lab
        .publish(&keys, &b, enrolled.as_ref(), ACK_TIMEOUT)
        .expect("publish b");
    assert_eq!(outcome.name(), "accepted", "{outcome:?}");
    assert_eq!(suit.serving().as_deref(), Some("model-b"));
}

/// A device name the tests know is valid.
fn dev(name: &str) -> gaitcast_bridge::DeviceName {
    gaitcast_bridge::DeviceName::new(name).expect("device name")
}
