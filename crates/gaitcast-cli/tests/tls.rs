//! The suit link over mutual TLS end to end, as an operator runs it: `gaitcast
//! keys tls-ca` and `tls-cert` make the lab's CA and the lab's and a suit's certificates; a
//! `gaitcast suit` child process listens on a `tls/` endpoint with its certificate; `gaitcast
//! publish` connects with the lab's and is recorded accepted; `gaitcast suits --live` shows the
//! suit's signed status as authenticated. Plain tcp off loopback is refused before anything
//! happens unless `--insecure-plain-tcp` is given, which then warns at every start; a `tls/`
//! endpoint without the TLS files is refused and says which flags are missing.

mod common;

use common::{csv, fails, free_port, gaitcast, ok, spawn, text};
use std::time::{Duration, Instant};

#[test]
fn certificates_publish_over_mutual_tls_and_a_signed_status() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    common::run_tiny(d, "tls");
    let model = common::model_ids(d).into_iter().next().expect("a model");
    let device = "suit-t";
    ok(&["keys", "generate"], d);
    ok(&["keys", "generate", "--suit", device], d);
    ok(
        &["keys", "enroll", "--suit", device, "keys/suits/suit-t.pub"],
        d,
    );

    // The CA, the lab's and the suit's certificates.
    let said = ok(&["keys", "tls-ca"], d);
    assert!(said.contains("keys/tls/ca.crt"), "{said}");
    let again = fails(&["keys", "tls-ca"], d);
    assert!(again.contains("already exists"), "{again}");
    let said = ok(&["keys", "tls-cert", "--lab", "--san", "lab.example"], d);
    assert!(said.contains("gaitcast-lab"), "{said}");
    assert!(said.contains("lab.example"), "{said}");
    let said = ok(&["keys", "tls-cert", "--suit", device], d);
    assert!(said.contains("gaitcast-suit-suit-t"), "{said}");
    let neither = fails(&["keys", "tls-cert"], d);
    assert!(neither.contains("--lab or --suit"), "{neither}");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        for key in [
            "keys/tls/ca.key",
            "keys/tls/lab.key",
            "keys/tls/suits/suit-t.key",
        ] {
            let mode = std::fs::metadata(d.join(key))
                .expect(key)
                .permissions()
                .mode();
            assert_eq!(mode & 0o777, 0o600, "{key}");
        }
    }

    // A tls endpoint without the files, and plain tcp off loopback: refused before any
    // number is issued (listening on every interface sends nothing anywhere).
    let port = free_port();
    let tls_endpoint = format!("tls/127.0.0.1:{port}");
    let no_files = fails(
        &[
            "publish",
            &model,
            "--suit",
            device,
            "--listen",
            &tls_endpoint,
        ],
        d,
    );
    assert!(no_files.contains("needs a TLS identity"), "{no_files}");
    let open = format!("tcp/0.0.0.0:{port}");
    let plain = fails(&["publish", &model, "--suit", device, "--listen", &open], d);
    assert!(plain.contains("plain tcp off loopback"), "{plain}");
    assert!(plain.contains("--insecure-plain-tcp"), "{plain}");
    let rows = csv("SELECT count(*) AS n FROM deployments", d);
    assert_eq!(rows.trim(), "n\n0", "refusals record nothing: {rows}");
    let o = gaitcast(
        &[
            "suit",
            "--device",
            device,
            "--listen",
            &open,
            "--insecure-plain-tcp",
            "--for",
            "0.5",
        ],
        d,
    );
    let (stdout, stderr) = text(&o);
    assert!(o.status.success(), "{stdout}{stderr}");
    assert!(
        stderr.contains("warning:") && stderr.contains("plain tcp off loopback"),
        "{stderr}"
    );

    // The suit listens over TLS with its certificate; the lab connects with its own.
    let _suit = spawn(
        &[
            "suit",
            "--device",
            device,
            "--key",
            "keys/suits/suit-t.key",
            "--tls-dir",
            "keys/tls",
            "--listen",
            &tls_endpoint,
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
            "--connect",
            &tls_endpoint,
            "--tls-dir",
            "keys/tls",
            "--timeout",
            "30",
        ],
        d,
    );
    let (stdout, stderr) = text(&o);
    assert!(o.status.success(), "{stdout}{stderr}");
    assert!(stdout.contains("mutual TLS"), "{stdout}");
    assert!(stdout.contains(": accepted — verified"), "{stdout}");
    let rows = csv(
        "SELECT outcome, count(*) AS n FROM deployments GROUP BY 1",
        d,
    );
    assert_eq!(rows.trim(), "outcome,n\naccepted,1", "{rows}");

    // Its status, signed over the lab's nonce and checked against the enrolled key. (The
    // suit's queryable reaches a new session a moment after it connects: a few tries.)
    let deadline = Instant::now() + Duration::from_secs(30);
    let live = loop {
        let out = ok(
            &[
                "suits",
                "--live",
                "--connect",
                &tls_endpoint,
                "--tls-dir",
                "keys/tls",
                "--timeout",
                "3",
            ],
            d,
        );
        if out.contains("suit-t [") || Instant::now() > deadline {
            break out;
        }
    };
    assert!(live.contains("suit-t [authenticated]"), "{live}");
    assert!(live.contains(&format!("model {model}")), "{live}");
}
