//! The bridge end to end across processes: `gaitcast keys generate`, a `gaitcast suit`
//! process, `gaitcast publish` / `rollback` / `suits` over zenoh on loopback, deployments in
//! the registry, `gaitcast suit eval` writing the suit views, and the report showing them.

mod common;

use common::{csv, fails, free_port, gaitcast, ok, spawn, text};

#[test]
fn publish_rollback_and_suits_across_processes_then_offline_evaluation() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    common::run_tiny(d, "suit-tiny");
    let ids = common::model_ids(d);
    assert_eq!(ids.len(), 3, "{ids:?}");

    let keys = ok(&["keys", "generate"], d);
    assert!(keys.contains("keys/lab.pub"), "{keys}");
    assert!(fails(&["keys", "generate"], d).contains("already exists"));
    // The suit's own key, enrolled at the lab: only acks it signs count as accepted.
    let suit_keys = ok(&["keys", "generate", "--suit", "suit-t"], d);
    assert!(suit_keys.contains("keys/suits/suit-t.key"), "{suit_keys}");
    let enrolled = ok(
        &[
            "keys",
            "enroll",
            "--suit",
            "suit-t",
            "keys/suits/suit-t.pub",
        ],
        d,
    );
    assert!(enrolled.contains("enrolled suit key"), "{enrolled}");

    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let suit = spawn(
        &[
            "suit",
            "--device",
            "suit-t",
            "--key",
            "keys/suits/suit-t.key",
            "--connect",
            &endpoint,
            "--for",
            "120",
        ],
        d,
    );
    let publish = |id: &str, extra: &[&str]| {
        let mut args = vec![
            "publish",
            id,
            "--suit",
            "suit-t",
            "--listen",
            &endpoint,
            "--timeout",
            "30",
        ];
        args.extend_from_slice(extra);
        gaitcast(&args, d)
    };

    let o = publish(&ids[0], &[]);
    let (out, err) = text(&o);
    assert!(o.status.success(), "{out}{err}");
    assert!(out.contains("accepted"), "{out}");
    let o = publish(&ids[1], &[]);
    assert!(o.status.success(), "{}", text(&o).0);

    // A bundle signed by a key the suit does not trust is rejected and recorded as such.
    ok(&["keys", "generate", "--out", "keys/other"], d);
    let o = publish(&ids[2], &["--key", "keys/other.key"]);
    let (out, _) = text(&o);
    assert!(!o.status.success(), "{out}");
    assert!(
        out.contains("rejected") && out.contains("does not trust"),
        "{out}"
    );

    let back = ok(
        &[
            "rollback",
            "--suit",
            "suit-t",
            "--listen",
            &endpoint,
            "--timeout",
            "30",
        ],
        d,
    );
    assert!(
        back.contains(&format!("back from {} to {}", ids[1], ids[0])),
        "{back}"
    );
    // The rollback is a new bundle of the earlier model, numbered above every bundle before
    // it (1 and 2 accepted, 3 refused): the suit takes it, where a replay of bundle 1 would be
    // refused as `rollback`. The counter lives beside the suit's state, outside the catalog.
    assert!(back.contains("for suit-t, sequence 4,"), "{back}");
    let counter = d.join("registry/suits/suit-t/sequence");
    assert_eq!(
        std::fs::read_to_string(&counter).expect("counter").trim(),
        "4"
    );
    let suits = ok(&["suits"], d);
    assert!(
        suits.contains(&format!("suit-t: serves {}", ids[0])),
        "{suits}"
    );
    assert_eq!(suits.matches(" accepted ").count(), 3, "{suits}");
    assert_eq!(suits.matches(" rejected ").count(), 1, "{suits}");
    assert!(suits.contains("untrusted-key"), "{suits}");
    let rows = csv(
        "SELECT outcome, count(*) FROM deployments GROUP BY 1 ORDER BY 1",
        d,
    );
    assert_eq!(
        rows.trim(),
        "outcome,count_star()\naccepted,3\nrejected,1",
        "{rows}"
    );

    // A suit that joins later (fresh state, the first one gone) gets its current bundle from
    // `gaitcast bridge serve`, which serves what each suit last accepted.
    drop(suit);
    let serve = spawn(
        &["bridge", "serve", "--listen", &endpoint, "--for", "60"],
        d,
    );
    let late = ok(
        &[
            "suit",
            "--device",
            "suit-t",
            "--connect",
            &endpoint,
            "--state",
            "late",
            "--replay",
            "data/synthetic",
            "--pace",
            "max",
            "--wait-model",
            "30",
        ],
        d,
    );
    assert!(
        late.contains(&format!("serving {}; input starts", ids[0])),
        "{late}"
    );
    assert!(late.contains("steps (SA"), "{late}");
    drop(serve);

    // A rebuilt catalog does not reset the numbers (they live outside it); a bad validity
    // is refused before anything is built.
    ok(&["registry", "rebuild"], d);
    assert_eq!(
        std::fs::read_to_string(&counter).expect("counter").trim(),
        "4"
    );
    assert!(
        fails(
            &["publish", &ids[0], "--suit", "suit-t", "--valid-for", "0d"],
            d
        )
        .contains("above 0")
    );
    assert!(
        fails(
            &["publish", &ids[0], "--suit", "suit-t", "--valid-for", "2w"],
            d
        )
        .contains("s, m, h or d")
    );

    // A suit without an enrolled key is refused before anything is numbered or sent, saying
    // how to enroll one; with --allow-unenrolled it is published, and nobody answers on
    // another port: the publication times out and says so.
    let lonely = format!("tcp/127.0.0.1:{}", free_port());
    let publish_nobody = |extra: &[&str]| {
        let mut args = vec![
            "publish",
            &ids[0],
            "--suit",
            "nobody",
            "--listen",
            &lonely,
            "--timeout",
            "1",
        ];
        args.extend_from_slice(extra);
        fails(&args, d)
    };
    let out = publish_nobody(&[]);
    assert!(
        out.contains("no suit key is enrolled for nobody") && out.contains("gaitcast keys enroll"),
        "{out}"
    );
    assert!(!d.join("registry/suits/nobody/sequence").exists());
    let out = publish_nobody(&["--allow-unenrolled"]);
    assert!(out.contains("timeout"), "{out}");
    assert!(out.contains("never accepted"), "{out}");

    // The same pipeline offline: every fold's model on its held-out user.
    let eval = ok(
        &["suit", "eval", "suit-tiny:tcn", "--data", "data/synthetic"],
        d,
    );
    assert!(eval.contains("[3/3]"), "{eval}");
    let users = csv(
        "SELECT count(DISTINCT \"user\"), count(DISTINCT model_id), count(*) > 0 FROM suit_steps",
        d,
    );
    assert_eq!(users.lines().nth(1), Some("3,3,true"), "{users}");
    let bad = fails(&["suit", "eval", "no-such:tcn"], d);
    assert!(bad.contains("no model matches"), "{bad}");

    // The experiment's report shows the evaluation: a row per held-out user with its steps.
    let report = ok(&["report", "suit-tiny"], d);
    assert!(report.contains("reports/suit-tiny/index.html"), "{report}");
    let html = std::fs::read_to_string(d.join("reports/suit-tiny/index.html")).expect("report");
    assert!(html.contains("data-section=\"suit\""), "no suit section");
    assert!(html.contains("<svg data-plot=\"suit\""), "no suit plot");
    let per_user = csv(
        "SELECT \"user\", count(*) FROM suit_steps GROUP BY 1 ORDER BY 1",
        d,
    );
    for line in per_user.lines().skip(1) {
        let (user, steps) = line.split_once(',').expect("two columns");
        let at = html
            .find(&format!("<tr data-model=\"tcn\" data-user=\"{user}\">"))
            .unwrap_or_else(|| panic!("no suit row for user {user}"));
        let row = &html[at..at + html[at..].find("</tr>").expect("row end")];
        assert!(
            row.contains(&format!("data-stat=\"steps\">{steps}<")),
            "{user}: {row}"
        );
    }
    assert_eq!(per_user.lines().count(), 4, "{per_user}");
}

#[test]
fn bad_suit_input_names_the_file_and_says_each_cause_once() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let out = fails(&["suit", "--device", "s1", "--trust", "missing.pub"], d);
    assert!(out.contains("missing.pub: cannot read the key"), "{out}");
    assert_eq!(out.matches("No such file or directory").count(), 1, "{out}");
    std::fs::write(d.join("bad.pub"), "not a key\n").expect("write");
    let out = fails(&["suit", "--device", "s1", "--trust", "bad.pub"], d);
    assert!(out.contains("bad.pub: the first line is not"), "{out}");
    let out = fails(&["suit", "--device", "a/b", "--trust", "bad.pub"], d);
    assert!(out.contains("bad.pub"), "{out}");
    let out = fails(&["publish", "best", "--suit", "s1"], d);
    assert!(out.contains("no registry yet"), "{out}");
}
