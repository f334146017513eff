//! Forged acks against the lab: the lab is a `gaitcast publish` child
//! process; an attacker in this test process, a plain zenoh client on loopback speaking the
//! documented keys, answers its bundle with hand-written `{"accepted": true, ...}` acks, one
//! unsigned and one signed by a key that is not the suit's enrolled one. Neither may make the
//! registry record an accepted deployment, and the lab must say why. Then a real suit
//! (`gaitcast suit`, the program of `gaitcast-suit`) with its enrolled key is accepted.

mod common;

use common::{csv, free_port, gaitcast, ok, spawn, text};
use gaitcast_bridge::{Ack, Lab, NetConfig, SuitKey, SuitKeys, bundle};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

/// Starts `gaitcast publish <model> --suit <device>` as the lab, listening on `endpoint`.
fn lab_process(dir: &Path, model: &str, device: &str, endpoint: &str, timeout: &str) -> Child {
    Command::new(common::bin())
        .args([
            "publish",
            model,
            "--suit",
            device,
            "--listen",
            endpoint,
            "--timeout",
            timeout,
        ])
        .current_dir(dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("gaitcast publish")
}

/// The attacker: waits for the lab's bundle on the suit's model key and answers it with the
/// ack `forge` writes (given the bundle's sha256 and sequence); returns the JSON it put.
fn forge_answer(
    endpoint: &str,
    device: &str,
    forge: impl Fn(&str, Option<u64>) -> Ack,
) -> serde_json::Value {
    let attacker = Lab::open(&NetConfig {
        listen: vec![],
        connect: vec![endpoint.to_string()],
    })
    .expect("attacker session");
    let keys = SuitKeys::new(device).expect("keys");
    // The lab repeats its put every half second until it is answered.
    let bytes = attacker
        .receive_one(&keys.model(), Duration::from_secs(30))
        .expect("receive")
        .expect("the lab's bundle reached the attacker");
    let sha = bundle::sha256_hex(&bytes);
    let sequence = bundle::peek(&bytes).ok().map(|m| m.sequence);
    let ack = forge(&sha, sequence);
    let json = serde_json::to_vec(&ack).expect("json");
    // Several times, so that the lab's subscription surely sees one.
    for _ in 0..5 {
        attacker
            .put_raw(&keys.ack(), json.clone())
            .expect("put ack");
        std::thread::sleep(Duration::from_millis(200));
    }
    serde_json::from_slice(&json).expect("json")
}

/// Writes the attacker's ack for a bundle's sha256 and sequence.
type Forge<'a> = Box<dyn Fn(&str, Option<u64>) -> Ack + 'a>;

fn hand_written(device: &str, sha: &str, sequence: Option<u64>) -> Ack {
    Ack {
        device: device.into(),
        bundle_sha256: sha.into(),
        model_id: None,
        accepted: true,
        code: "accepted".into(),
        reason: "verified and installed (forged)".into(),
        serving: None,
        at: "2026-01-01T00:00:00Z".into(),
        sequence,
        key_id: None,
        signature: None,
        root_version: None,
        stale: false,
    }
}

#[test]
fn forged_acks_never_record_an_accepted_deployment_and_a_signed_one_does() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    common::run_tiny(d, "acks");
    let model = common::model_ids(d).into_iter().next().expect("a model");
    ok(&["keys", "generate"], d);
    let device = "suit-f";
    ok(&["keys", "generate", "--suit", device], d);
    ok(
        &["keys", "enroll", "--suit", device, "keys/suits/suit-f.pub"],
        d,
    );
    // Enrolling another key over it needs --replace.
    ok(
        &["keys", "generate", "--suit", device, "--out", "keys/other"],
        d,
    );
    let again = common::fails(&["keys", "enroll", "--suit", device, "keys/other.pub"], d);
    assert!(again.contains("--replace"), "{again}");
    // One device-name rule everywhere: a name that could never be published to (a dot is
    // zenoh key syntax) is refused at enrollment, as at publishing and TLS issue.
    let dotted = common::fails(
        &[
            "keys",
            "enroll",
            "--suit",
            "suit.01",
            "keys/suits/suit-f.pub",
        ],
        d,
    );
    assert!(
        dotted.contains("suit.01") && dotted.contains("1 to 64 ASCII letters"),
        "{dotted}"
    );
    let wrong = SuitKey::read(&d.join("keys/other.key")).expect("the wrong key");

    // Attack 1: an unsigned, hand-written accepted ack. Attack 2: the same signed (correctly,
    // over the right sha256 and sequence) by a key that is not the enrolled one, claiming it
    // is the enrolled key's id or naming its own.
    let enrolled_id = SuitKey::read(&d.join("keys/suits/suit-f.key"))
        .expect("suit key")
        .id();
    let attacks: Vec<(&str, Forge<'_>, &str)> = vec![
        (
            "unsigned",
            Box::new(|sha, seq| hand_written(device, sha, seq)),
            "the ack is unsigned",
        ),
        (
            "foreign key",
            Box::new(|sha, seq| {
                let mut ack = hand_written(device, sha, seq);
                ack.sign(&wrong);
                ack
            }),
            "not by the enrolled suit key",
        ),
        (
            "foreign key claiming the enrolled id",
            Box::new(|sha, seq| {
                let mut ack = hand_written(device, sha, seq);
                ack.sign(&wrong);
                ack.key_id = Some(enrolled_id.clone());
                ack
            }),
            "the signature is not the enrolled suit key",
        ),
        (
            "another sequence",
            Box::new(|sha, seq| hand_written(device, sha, seq.map(|s| s + 7))),
            "the ack names sequence",
        ),
    ];
    for (name, forge, why) in &attacks {
        let endpoint = format!("tcp/127.0.0.1:{}", free_port());
        // The lab ends by itself after its 4 s timeout.
        let lab = lab_process(d, &model, device, &endpoint, "4");
        let forged = forge_answer(&endpoint, device, forge);
        assert_eq!(forged["accepted"], true, "{name}");
        let out = lab.wait_with_output().expect("the lab ends");
        let (stdout, stderr) = text(&out);
        assert!(!out.status.success(), "{name}: {stdout}{stderr}");
        assert!(
            stdout.contains(": unverified-ack — not counted:") && stdout.contains(why),
            "{name}: {stdout}{stderr}"
        );
    }
    let rows = csv(
        "SELECT outcome, count(*) FROM deployments GROUP BY 1 ORDER BY 1",
        d,
    );
    assert_eq!(
        rows.trim(),
        "outcome,count_star()\nunverified-ack,4",
        "{rows}"
    );
    let details = csv("SELECT detail FROM deployments ORDER BY id", d);
    assert!(details.contains("the ack is unsigned"), "{details}");
    assert!(
        details.contains("the ack claimed accepted (accepted=true)"),
        "{details}"
    );
    // Nothing was accepted: the suit serves nothing as far as the lab knows, and there is
    // nothing a rollback could trust.
    let suits = ok(&["suits"], d);
    assert!(
        suits.contains("suit-f: serves nothing accepted yet"),
        "{suits}"
    );
    let back = common::fails(&["rollback", "--suit", device, "--timeout", "1"], d);
    assert!(back.contains("no accepted deployment"), "{back}");

    // The real suit with its enrolled key: accepted.
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let _suit = spawn(
        &[
            "suit",
            "--device",
            device,
            "--key",
            "keys/suits/suit-f.key",
            "--connect",
            &endpoint,
            "--for",
            "120",
        ],
        d,
    );
    let o = gaitcast(
        &[
            "publish",
            &model,
            "--suit",
            device,
            "--listen",
            &endpoint,
            "--timeout",
            "30",
        ],
        d,
    );
    let (stdout, stderr) = text(&o);
    assert!(o.status.success(), "{stdout}{stderr}");
    assert!(stdout.contains(": accepted — verified"), "{stdout}");
    let rows = csv(
        "SELECT outcome, count(*) FROM deployments GROUP BY 1 ORDER BY 1",
        d,
    );
    assert_eq!(
        rows.trim(),
        "outcome,count_star()\naccepted,1\nunverified-ack,4",
        "{rows}"
    );
    let suits = ok(&["suits"], d);
    assert!(
        suits.contains(&format!("suit-f: serves {model}")),
        "{suits}"
    );
}
