//! The `gaitcast-suit` binary as a separate process on loopback: a lab session in the test
//! publishes bundles to it and reads its acks and its state folder.

#[path = "../../gaitcast-bridge/tests/common/mod.rs"]
mod common;

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use gaitcast_bridge::{Lab, LabKey, NetConfig, PublishOutcome, SuitKeys};

const ACK_TIMEOUT: Duration = Duration::from_secs(30);

/// The suit process, killed when the test ends (also on a failed assertion).
struct Suit(Child);

impl Drop for Suit {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn spawn(args: &[&str], dir: &Path) -> Suit {
    let child = Command::new(env!("CARGO_BIN_EXE_gaitcast-suit"))
        .args(args)
        .current_dir(dir)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start gaitcast-suit");
    Suit(child)
}

#[test]
fn the_suit_binary_accepts_a_trusted_bundle_and_rejects_a_foreign_one() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let key = common::lab_key();
    let (_, public) = key.write(&d.join("keys/lab")).expect("keys");
    let good = common::build(&common::model_dir(d, "m", 1), "model-e2e", &key);
    let foreign = common::build(
        &common::model_dir(d, "f", 2),
        "model-foreign",
        &LabKey::from_seed([9; 32]),
    );

    let port = common::free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let lab = Lab::open(&NetConfig {
        listen: vec![endpoint.clone()],
        connect: vec![],
    })
    .expect("lab session");
    let _suit = spawn(
        &[
            "--device",
            "suit-e2e",
            "--trust",
            public.to_str().expect("utf-8 path"),
            "--state",
            "state",
            "--connect",
            &endpoint,
            "--for",
            "120",
        ],
        d,
    );
    let keys = SuitKeys::new("suit-e2e").expect("keys");

    let ack = match lab.publish(&keys, &good, ACK_TIMEOUT).expect("publish") {
        PublishOutcome::Accepted(ack) => ack,
        other => panic!("expected an accepted ack, got {other:?}"),
    };
    assert_eq!(ack.code, "accepted");
    assert_eq!(ack.device, "suit-e2e");
    assert_eq!(ack.bundle_sha256, good.sha256);
    assert_eq!(ack.serving.as_deref(), Some("model-e2e"));
    // The process installed it where its layout says: models/<sha16>/bundle, and the pointer.
    let state = d.join("state");
    let folder = format!("models/{}", &good.sha256[..16]);
    assert_eq!(
        std::fs::read(state.join(&folder).join("bundle")).expect("installed bundle"),
        good.bytes
    );
    let pointer: serde_json::Value =
        serde_json::from_slice(&std::fs::read(state.join("current.json")).expect("pointer"))
            .expect("json");
    assert_eq!(pointer["folder"], folder.as_str());
    assert_eq!(pointer["model_id"], "model-e2e");

    // A bundle signed by a key the suit does not trust is refused; the old model stays.
    let ack = match lab.publish(&keys, &foreign, ACK_TIMEOUT).expect("publish") {
        PublishOutcome::Rejected(ack) => ack,
        other => panic!("expected a rejection, got {other:?}"),
    };
    assert_eq!(ack.code, "untrusted-key");
    assert_eq!(ack.serving.as_deref(), Some("model-e2e"));
}

#[test]
fn the_suit_binary_names_a_bad_trust_file_and_fails() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = Command::new(env!("CARGO_BIN_EXE_gaitcast-suit"))
        .args(["--device", "s1", "--trust", "missing.pub", "--for", "0"])
        .current_dir(dir.path())
        .output()
        .expect("run gaitcast-suit");
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("missing.pub: cannot read the key"),
        "{stderr}"
    );
    assert_eq!(
        stderr.matches("No such file or directory").count(),
        1,
        "{stderr}"
    );
}
