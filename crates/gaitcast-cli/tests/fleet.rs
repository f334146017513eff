//! Aliases and fleet rollout end to end, over real `gaitcast suit` processes on loopback: an
//! alias moved twice with its history kept, a staged rollout halted by a suit that does not
//! answer (the next stage left untouched), a group publication by alias, and the SQL views
//! `current_aliases` and `fleet`.

mod common;

use common::{csv, fails, free_port, gaitcast, ok, spawn, text};

#[test]
fn aliases_move_with_history_and_a_staged_rollout_halts_on_a_silent_suit() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    common::run_tiny(d, "fleet-tiny");
    let ids = common::model_ids(d);
    assert_eq!(ids.len(), 3, "{ids:?}");

    // Aliases: set, moved, listed, their history, and a name that is not set.
    let set = ok(&["model", "alias", "set", "production", &ids[0]], d);
    assert!(set.contains(&format!("@production → {}", ids[0])), "{set}");
    ok(
        &[
            "model",
            "alias",
            "set",
            "production",
            &ids[1],
            "--note",
            "better on p02",
        ],
        d,
    );
    ok(&["model", "alias", "set", "candidate", &ids[2]], d);
    let history = ok(&["model", "alias", "history", "production"], d);
    assert_eq!(history.lines().count(), 2, "{history}");
    assert!(history.lines().next().is_some_and(|l| l.contains(&ids[0])));
    assert!(history.contains("better on p02"), "{history}");
    let list = ok(&["model", "alias", "list"], d);
    assert!(list.contains(&format!("@production  {}", ids[1])), "{list}");
    let aliases = csv(
        "SELECT alias, model_id, changes FROM current_aliases ORDER BY 1",
        d,
    );
    assert_eq!(
        aliases.trim(),
        format!(
            "alias,model_id,changes\ncandidate,{},1\nproduction,{},2",
            ids[2], ids[1]
        )
    );
    let missing = fails(&["model", "alias", "set", "x", "nonexistent"], d);
    assert!(missing.contains("nonexistent"), "{missing}");

    ok(&["keys", "generate"], d);
    for suit in ["suit-a", "suit-b", "suit-c"] {
        ok(&["keys", "generate", "--suit", suit], d);
        let public = format!("keys/suits/{suit}.pub");
        ok(&["keys", "enroll", "--suit", suit, &public], d);
    }
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    // suit-a and suit-b run; suit-c is enrolled but switched off.
    let suit = |name: &str| {
        let key = format!("keys/suits/{name}.key");
        spawn(
            &[
                "suit",
                "--device",
                name,
                "--key",
                &key,
                "--connect",
                &endpoint,
                "--for",
                "120",
            ],
            d,
        )
    };
    let _a = suit("suit-a");
    let _b = suit("suit-b");
    let publish = |model: &str, suits: &str, extra: &[&str]| {
        let mut args = vec![
            "publish",
            model,
            "--suit",
            suits,
            "--listen",
            &endpoint,
            "--timeout",
            "15",
        ];
        args.extend_from_slice(extra);
        gaitcast(&args, d)
    };

    // Staged: half of three is two (suit-a, suit-c) first; suit-c is silent, so suit-b is
    // left on what it serves.
    let o = publish(&ids[0], "suit-a,suit-c,suit-b", &["--stage", "0.5"]);
    let (out, err) = text(&o);
    assert!(!o.status.success(), "a halted rollout fails: {out}{err}");
    assert!(out.contains("stage 1 of 2: 2 suit(s)"), "{out}");
    assert!(
        out.contains("halted after stage 1: suit-c did not accept"),
        "{out}"
    );
    let line = |device: &str| {
        out.lines()
            .find(|l| l.trim_start().starts_with(device) && l.contains(" stage "))
            .unwrap_or_else(|| panic!("no status line for {device} in {out}"))
            .to_owned()
    };
    assert!(line("suit-a").ends_with("accepted"), "{out}");
    assert!(line("suit-c").contains("unreachable"), "{out}");
    assert!(line("suit-b").contains("not published (halted)"), "{out}");
    let b_deployments = csv("SELECT count(*) FROM deployments WHERE suit = 'suit-b'", d);
    assert_eq!(b_deployments.lines().nth(1), Some("0"), "suit-b untouched");

    // By alias, to the two that run: both accept the model @production names.
    let o = publish("@production", "suit-a,suit-b", &[]);
    let (out, err) = text(&o);
    assert!(o.status.success(), "{out}{err}");
    assert!(out.contains("alias @production"), "{out}");
    assert!(
        out.contains(&format!("rollout of {} to 2 suit(s)", ids[1])),
        "{out}"
    );
    let fleet = csv(
        "SELECT suit, serving, aliases, last_outcome FROM fleet ORDER BY 1",
        d,
    );
    assert_eq!(
        fleet.trim(),
        format!(
            "suit,serving,aliases,last_outcome\nsuit-a,{m},production,accepted\nsuit-b,{m},production,accepted\nsuit-c,,,timeout",
            m = ids[1]
        ),
        "{fleet}"
    );
    // The deployment page of the reports.
    let all = ok(&["report", "--all"], d);
    assert!(all.contains("deployments: "), "{all}");
    let page = std::fs::read_to_string(d.join("reports/deployments.html")).expect("the page");
    let row = &page[page.find("<tr data-suit=\"suit-a\">").expect("suit-a")..];
    let row = &row[..row.find("</tr>").expect("row end")];
    assert!(row.contains(&ids[1]) && row.contains("production"), "{row}");
    assert_eq!(
        page.matches("data-current=\"true\"").count(),
        2,
        "two aliases now"
    );
    assert!(page.contains("better on p02"));
    let index = std::fs::read_to_string(d.join("reports/index.html")).expect("index");
    assert!(index.contains("deployments.html"), "linked from the index");

    let unknown = fails(&["publish", "@nope", "--suit", "suit-a"], d);
    assert!(
        unknown.contains("aliases: @candidate, @production"),
        "{unknown}"
    );
}
