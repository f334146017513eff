//! The `gaitcast-suit` binary as a separate process on loopback: a lab session in the test
//! publishes bundles to it and reads its acks and its state folder. The documented attacks
//! on the receive path are mounted here, against the real program: a replayed older bundle,
//! an expired one, one for another device, an old-format one, and a flood of oversized and
//! garbage payloads (its memory read from `/proc/<pid>/status`).

#[path = "../../gaitcast-bridge/tests/common/mod.rs"]
mod common;

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use gaitcast_bridge::bundle::Bundle;
use gaitcast_bridge::{Ack, Lab, LabKey, NetConfig, PublishOutcome, SuitKeys, SuitStatus};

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
    // Every suit signs its acks with the tests' suit key, which the tests' labs enroll.
    let key = dir.join("keys/suit.key");
    if !key.exists() {
        common::suit_key()
            .write(&dir.join("keys/suit"))
            .expect("suit key");
    }
    let child = Command::new(env!("CARGO_BIN_EXE_gaitcast-suit"))
        .args(args)
        .args(["--key", "keys/suit.key"])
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

    let ack = match lab
        .publish(
            &keys,
            &good,
            Some(&common::suit_key().public()),
            ACK_TIMEOUT,
        )
        .expect("publish")
    {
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
    let ack = match lab
        .publish(
            &keys,
            &foreign,
            Some(&common::suit_key().public()),
            ACK_TIMEOUT,
        )
        .expect("publish")
    {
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

#[test]
fn the_suit_binary_refuses_plain_tcp_off_loopback_unless_told_and_then_warns() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    common::lab_key().write(&d.join("keys/lab")).expect("keys");
    // Listening on every interface: off loopback, and nothing is sent anywhere.
    let open = format!("tcp/0.0.0.0:{}", common::free_port());
    let run = |extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_gaitcast-suit"))
            .args(["--device", "s1", "--listen", &open, "--for", "0.5"])
            .args(extra)
            .current_dir(d)
            .output()
            .expect("run gaitcast-suit")
    };
    let refused = run(&[]);
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(!refused.status.success(), "{stderr}");
    assert!(
        stderr.contains(&open) && stderr.contains("--insecure-plain-tcp"),
        "{stderr}"
    );
    let allowed = run(&["--insecure-plain-tcp"]);
    let stderr = String::from_utf8_lossy(&allowed.stderr);
    assert!(allowed.status.success(), "{stderr}");
    assert!(
        stderr.contains("warning:") && stderr.contains(&open),
        "{stderr}"
    );
    // A tls endpoint without the suit's TLS files, and half of the file flags.
    let tls = format!("tls/127.0.0.1:{}", common::free_port());
    let out = Command::new(env!("CARGO_BIN_EXE_gaitcast-suit"))
        .args(["--device", "s1", "--connect", &tls, "--for", "0"])
        .current_dir(d)
        .output()
        .expect("run gaitcast-suit");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && stderr.contains("needs a TLS identity"),
        "{stderr}"
    );
    let out = Command::new(env!("CARGO_BIN_EXE_gaitcast-suit"))
        .args([
            "--device",
            "s1",
            "--connect",
            &tls,
            "--tls-ca",
            "ca.crt",
            "--for",
            "0",
        ])
        .current_dir(d)
        .output()
        .expect("run gaitcast-suit");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && stderr.contains("--tls-cert, --tls-key"),
        "{stderr}"
    );
}

fn lab_on(port: u16) -> Lab {
    Lab::open(&NetConfig {
        listen: vec![format!("tcp/127.0.0.1:{port}")],
        connect: vec![],
    })
    .expect("lab session")
}

/// The suit `device` as a process in `dir` (state in `dir/state`, trusting `dir/keys/lab.pub`),
/// connected to the lab on `port`.
fn spawn_suit(dir: &Path, device: &str, port: u16) -> Suit {
    let endpoint = format!("tcp/127.0.0.1:{port}");
    spawn(
        &[
            "--device",
            device,
            "--trust",
            "keys/lab.pub",
            "--state",
            "state",
            "--connect",
            &endpoint,
            "--for",
            "300",
        ],
        dir,
    )
}

fn send(lab: &Lab, keys: &SuitKeys, bytes: &[u8]) -> PublishOutcome {
    let sha = gaitcast_bridge::bundle::sha256_hex(bytes);
    lab.publish_bytes(
        keys,
        bytes,
        &sha,
        Some(&common::suit_key().public()),
        ACK_TIMEOUT,
    )
    .expect("publish")
}

fn accepted(outcome: PublishOutcome) -> Ack {
    match outcome {
        PublishOutcome::Accepted(ack) => ack,
        other => panic!("expected an accepted ack, got {other:?}"),
    }
}

fn rejected(outcome: PublishOutcome) -> Ack {
    match outcome {
        PublishOutcome::Rejected(ack) => ack,
        other => panic!("expected a rejection, got {other:?}"),
    }
}

fn status_of(lab: &Lab, device: &str) -> SuitStatus {
    for _ in 0..10 {
        let all = lab.suit_status(Duration::from_secs(3)).expect("status");
        if let Some(mine) = all.into_iter().find(|s| s.device == device) {
            return mine;
        }
    }
    panic!("{device} does not answer its status query")
}

/// A bundle for `device` alone with the next sequence number.
fn bundle_for(dir: &Path, model_id: &str, key: &LabKey, device: &str) -> Bundle {
    common::build_for(
        dir,
        model_id,
        key,
        &[device.to_string()],
        common::next_sequence(),
    )
}

#[test]
fn the_suit_process_refuses_a_replayed_an_expired_and_a_foreign_device_bundle() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let key = common::lab_key();
    key.write(&d.join("keys/lab")).expect("keys");
    let device = "suit-8";
    let (dir_a, dir_b) = (common::model_dir(d, "a", 1), common::model_dir(d, "b", 2));
    let dir_c = common::model_dir(d, "c", 3);
    let a = bundle_for(&dir_a, "model-a", &key, device);
    let b = bundle_for(&dir_b, "model-b", &key, device);
    assert!(a.manifest.sequence < b.manifest.sequence);

    let port = common::free_port();
    let lab = lab_on(port);
    let keys = SuitKeys::new(device).expect("keys");
    let suit = spawn_suit(d, device, port);
    accepted(
        lab.publish(&keys, &a, Some(&common::suit_key().public()), ACK_TIMEOUT)
            .expect("publish a"),
    );
    let ack = accepted(
        lab.publish(&keys, &b, Some(&common::suit_key().public()), ACK_TIMEOUT)
            .expect("publish b"),
    );
    assert_eq!(ack.serving.as_deref(), Some("model-b"));

    // The attacks, each validly signed by the lab: a captured older bundle, an expired one,
    // one for another suit, one of the old format.
    let now = gaitcast_bridge::bundle::unix_now();
    let expired = common::resign(
        &bundle_for(&dir_c, "model-c", &key, device).bytes,
        &key,
        |m| m["expires_at_unix"] = (now - 60).into(),
    );
    let foreign = bundle_for(&dir_c, "model-c", &key, "suit-other").bytes;
    let old_format = common::resign(
        &bundle_for(&dir_c, "model-c", &key, device).bytes,
        &key,
        |m| {
            let m = m.as_object_mut().expect("object");
            for field in ["devices", "sequence", "expires_at_unix"] {
                m.remove(field);
            }
            m.insert("format_version".into(), 1.into());
        },
    );
    let mut table = Vec::new();
    for (attack, bytes, code) in [
        ("replay of the older bundle A", &a.bytes, "rollback"),
        ("expired bundle", &expired, "expired"),
        ("bundle for another device", &foreign, "wrong-device"),
        (
            "bundle of format version 1",
            &old_format,
            "unsupported-format",
        ),
    ] {
        let ack = rejected(send(&lab, &keys, bytes));
        assert_eq!(ack.code, code, "{attack}: {}", ack.reason);
        assert_eq!(ack.serving.as_deref(), Some("model-b"), "{attack}");
        table.push(format!(
            "{attack} → {} ({}), serving {:?}",
            ack.code, ack.reason, ack.serving
        ));
    }
    // The bundle served, received again, changes nothing.
    let again = accepted(send(&lab, &keys, &b.bytes));
    assert_eq!(again.code, "already-serving");
    table.push(format!("re-send of the served bundle B → {}", again.code));
    let status = status_of(&lab, device);
    assert_eq!(status.model_id.as_deref(), Some("model-b"));
    assert_eq!(status.highest_sequence, Some(b.manifest.sequence));
    assert_eq!((status.accepted, status.rejected), (2, 4), "{status:?}");
    let persisted: serde_json::Value = serde_json::from_slice(
        &std::fs::read(d.join("state/sequence.json")).expect("sequence.json"),
    )
    .expect("json");
    assert_eq!(persisted["highest"], b.manifest.sequence);

    // Restarted, the suit still knows the highest number: the replay stays refused.
    drop(suit);
    let port = common::free_port();
    let lab = lab_on(port);
    let _suit = spawn_suit(d, device, port);
    let ack = rejected(send(&lab, &keys, &a.bytes));
    assert_eq!(ack.code, "rollback", "{}", ack.reason);
    assert_eq!(ack.serving.as_deref(), Some("model-b"));
    table.push(format!("replay of A after a restart → {}", ack.code));
    // Going back to model A is a new, higher-numbered bundle of it (what `gaitcast rollback`
    // publishes): accepted.
    let back = bundle_for(&dir_a, "model-a", &key, device);
    let ack = accepted(
        lab.publish(
            &keys,
            &back,
            Some(&common::suit_key().public()),
            ACK_TIMEOUT,
        )
        .expect("rollback"),
    );
    assert_eq!(ack.serving.as_deref(), Some("model-a"));
    table.push(format!(
        "model A as a new bundle (sequence {}) → {}",
        back.manifest.sequence, ack.code
    ));
    for row in table {
        println!("attack table: {row}");
    }
}

/// A process's resident memory and its peak, in KiB, from `/proc/<pid>/status`.
fn rss_kib(pid: u32) -> (u64, u64) {
    let text = std::fs::read_to_string(format!("/proc/{pid}/status")).expect("proc status");
    let field = |name: &str| {
        text.lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
            .unwrap_or_else(|| panic!("{name} in /proc/{pid}/status"))
    };
    (field("VmRSS:"), field("VmHWM:"))
}

#[test]
fn a_flood_of_oversized_and_garbage_payloads_leaves_the_suit_process_serving_in_bounded_memory() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let key = common::lab_key();
    key.write(&d.join("keys/lab")).expect("keys");
    let device = "suit-9";
    let dir_a = common::model_dir(d, "a", 1);
    let a = bundle_for(&dir_a, "model-a", &key, device);
    let port = common::free_port();
    let lab = lab_on(port);
    let keys = SuitKeys::new(device).expect("keys");
    let suit = spawn_suit(d, device, port);
    accepted(
        lab.publish(&keys, &a, Some(&common::suit_key().public()), ACK_TIMEOUT)
            .expect("publish a"),
    );
    let (before, _) = rss_kib(suit.0.id());

    // Bundles that pass every cheap check and fail only after loading and running the model
    // (slow to refuse, so they pile up in the queue), garbage of every small size, payloads
    // just over the suit's limit (refused from their size) and far over it (dropped by zenoh).
    let limit = gaitcast_bridge::bundle::DEFAULT_MAX_BYTES;
    let slow = common::resign(
        &bundle_for(&common::model_dir(d, "s", 4), "model-s", &key, device).bytes,
        &key,
        |m| {
            let v = m["expected_now"][5][0].as_f64().expect("f");
            m["expected_now"][5][0] = (v + 0.5).into();
        },
    );
    let mut seed = 0x2545_f491_4f6c_dd1d_u64;
    let mut garbage = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        let len = (seed % 4096) as usize + 1;
        (0..len)
            .map(|i| (seed >> (i % 56)) as u8)
            .collect::<Vec<u8>>()
    };
    let put = |bytes: Vec<u8>| lab.put_model(&keys, bytes).expect("put");
    let (mut slow_sent, mut garbage_sent, mut over_sent, mut huge_sent) = (0, 0, 0, 0);
    for round in 0..4 {
        for _ in 0..10 {
            put(slow.clone());
            slow_sent += 1;
        }
        for _ in 0..100 {
            put(garbage());
            garbage_sent += 1;
        }
        for _ in 0..3 {
            put(vec![0xA5; limit + 1]);
            over_sent += 1;
        }
        if round % 2 == 0 {
            put(vec![0x5A; 64 << 20]);
            huge_sent += 1;
        }
    }

    // Still serving, still answering: a new bundle goes through the same queue after the
    // flood, and is accepted.
    let next = bundle_for(&dir_a, "model-a2", &key, device);
    let ack = accepted(
        lab.publish(
            &keys,
            &next,
            Some(&common::suit_key().public()),
            ACK_TIMEOUT,
        )
        .expect("publish after"),
    );
    assert_eq!(ack.serving.as_deref(), Some("model-a2"));
    let status = status_of(&lab, device);
    let (after, peak) = rss_kib(suit.0.id());
    println!(
        "flood: sent {slow_sent} slow-to-refuse bundles, {garbage_sent} garbage payloads, \
         {over_sent} of {} bytes, {huge_sent} of 64 MiB; suit status: {status:?}",
        limit + 1
    );
    println!(
        "flood: suit RSS before {before} KiB, after {after} KiB (+{} KiB), peak {peak} KiB",
        after.saturating_sub(before)
    );
    assert_eq!(status.model_id.as_deref(), Some("model-a2"));
    assert_eq!(status.oversized, over_sent, "{status:?}");
    assert!(status.dropped > 0, "the queue never filled: {status:?}");
    // Nothing was answered twice or invented: every payload is refused, dropped, or was
    // never delivered (the 64 MiB ones).
    assert!(
        status.rejected + status.dropped <= slow_sent + garbage_sent + over_sent + 2,
        "{status:?}"
    );
    // The oversized ones, and at least one that reached the worker.
    assert!(status.rejected > over_sent, "{status:?}");
    assert!(
        after < before + 64 * 1024,
        "RSS grew from {before} KiB to {after} KiB"
    );
}
