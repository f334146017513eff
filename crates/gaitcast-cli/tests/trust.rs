//! The operator's guide (docs/trust.md) as a user runs it: a root of trust with 2 of 3 root
//! keys, a suit process enrolled with the root, publishing, rotating the publish key, revoking
//! a root key, a timestamp, renewing the root, the suit's signed status, withdrawing the suit — whose ack the lab then counts not — each
//! step through the `gaitcast` commands, over real zenoh sessions on loopback.

mod common;

use common::{csv, free_port, gaitcast, ok, spawn, text};

#[test]
fn the_operators_guide_runs_and_a_withdrawn_suits_ack_never_counts() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    common::run_tiny(d, "trust");
    let model = common::model_ids(d).into_iter().next().expect("a model");
    let device = "suit-r";
    ok(&["keys", "generate", "--suit", device], d);
    ok(
        &["keys", "enroll", "--suit", device, "keys/suits/suit-r.pub"],
        d,
    );
    // The root: 3 root keys, 2 sign; the suit enrolled before is listed.
    let init = ok(
        &["keys", "root", "init", "--keys", "3", "--threshold", "2"],
        d,
    );
    assert!(init.contains("suits listed: suit-r"), "{init}");
    let again = common::fails(&["keys", "root", "init"], d);
    assert!(again.contains("has a root already"), "{again}");
    let show = ok(&["keys", "root", "show"], d);
    assert!(
        show.contains("root v1") && show.contains("root: 2 of"),
        "{show}"
    );

    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let _suit = spawn(
        &[
            "suit",
            "--device",
            device,
            "--key",
            "keys/suits/suit-r.key",
            "--root",
            "registry/trust/roots/1.json",
            "--connect",
            &endpoint,
            "--for",
            "300",
        ],
        d,
    );
    let publish = |allow_unenrolled: bool| {
        let mut args = vec![
            "publish",
            model.as_str(),
            "--suit",
            device,
            "--listen",
            &endpoint,
            "--timeout",
            "30",
        ];
        if allow_unenrolled {
            args.push("--allow-unenrolled");
        }
        gaitcast(&args, d)
    };
    let o = publish(false);
    let (stdout, stderr) = text(&o);
    assert!(o.status.success(), "{stdout}{stderr}");
    assert!(stdout.contains(": accepted — verified"), "{stdout}");

    // Rotating the publish key: root v2, taken by the suit with the next bundle, signed by
    // the new key alone.
    let rotated = ok(&["keys", "rotate", "--role", "publish"], d);
    assert!(rotated.contains("root v2"), "{rotated}");
    let o = publish(false);
    let (stdout, stderr) = text(&o);
    assert!(o.status.success(), "{stdout}{stderr}");
    assert!(stdout.contains(": accepted"), "{stdout}");

    // Revoking one of the three root keys leaves 2 of 2: root v3. A key no role names is
    // refused with the reason.
    let show = ok(&["keys", "root", "show"], d);
    let root_key = show
        .lines()
        .find(|l| l.trim_start().starts_with("root: "))
        .and_then(|l| l.split('"').nth(1))
        .expect("a root key id")
        .to_string();
    let revoked = ok(&["keys", "revoke", &root_key], d);
    assert!(revoked.contains("root v3"), "{revoked}");
    let none = common::fails(&["keys", "revoke", "0000000000000000"], d);
    assert!(none.contains("no role of root v3 names key"), "{none}");
    let stamp = ok(&["keys", "timestamp"], d);
    assert!(stamp.contains("under root v3"), "{stamp}");
    let renewed = ok(&["keys", "root", "renew"], d);
    assert!(renewed.contains("root v4: renewed"), "{renewed}");
    // The suit's signed status, as the lab shows it: the root it took with the last bundle
    // (v2) and that it is fresh.
    // (The suit reconnects to each new lab session and its queryable reaches it a moment
    // later: a few tries.)
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
    let live = loop {
        let out = ok(
            &["suits", "--live", "--listen", &endpoint, "--timeout", "3"],
            d,
        );
        if out.contains("suit-r [") || std::time::Instant::now() > deadline {
            break out;
        }
    };
    assert!(
        live.contains("[authenticated]") && live.contains("root v2") && live.contains("fresh"),
        "{live}"
    );

    // A lab process that keeps its suits fresh: a statement every 2 s, each answered.
    let served = ok(
        &[
            "bridge",
            "serve",
            "--listen",
            &endpoint,
            "--renew-every",
            "2s",
            "--for",
            "7",
        ],
        d,
    );
    assert!(
        served.contains("suit-r: accepted — trust-accepted"),
        "{served}"
    );

    // Withdrawing the suit: root v5. The lab refuses to publish to it; forced, the suit
    // refuses the root that no longer lists it, and its (validly signed) ack is not counted.
    let out = ok(&["keys", "unenroll", "--suit", device], d);
    assert!(
        out.contains("root v5") && out.contains("withdrawn"),
        "{out}"
    );
    let refused = publish(false);
    let (stdout, stderr) = text(&refused);
    assert!(!refused.status.success(), "{stdout}{stderr}");
    assert!(stderr.contains("does not list suit-r"), "{stderr}");
    let forced = publish(true);
    let (stdout, stderr) = text(&forced);
    assert!(!forced.status.success(), "{stdout}{stderr}");
    assert!(
        stdout.contains(": unverified-ack — not counted"),
        "{stdout}"
    );
    let rows = csv(
        "SELECT outcome, count(*) FROM deployments GROUP BY 1 ORDER BY 1",
        d,
    );
    assert_eq!(
        rows.trim(),
        "outcome,count_star()\naccepted,2\nunverified-ack,1",
        "{rows}"
    );
    let details = csv("SELECT detail FROM deployments ORDER BY id DESC LIMIT 1", d);
    assert!(details.contains("root-omits-device"), "{details}");
}
