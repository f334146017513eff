//! What a crash or a damaged disk leaves behind: a torn Parquet file in a complete run, a torn
//! last line of the deployment log, a queue entry that can no longer be planned. Each is
//! detected, said, and never costs anything already written.

mod common;

use common::{fails, forest_spec, gaitcast, ok, output, synth};
use std::path::Path;

fn run_ids(dir: &Path) -> Vec<String> {
    let mut ids: Vec<String> = std::fs::read_dir(dir.join("registry/runs"))
        .expect("runs")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .filter(|n| !n.starts_with('.'))
        .collect();
    ids.sort();
    ids
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("mkdir");
    for entry in std::fs::read_dir(from).expect("folder") {
        let entry = entry.expect("entry");
        let target = to.join(entry.file_name());
        if entry.file_type().expect("type").is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).expect("copy");
        }
    }
}

fn commits(dir: &Path, run: &str) -> usize {
    std::fs::read_to_string(dir.join("registry/executions.jsonl"))
        .expect("execution log")
        .lines()
        .filter(|l| l.contains("\"event\":\"commit\"") && l.contains(run))
        .count()
}

#[test]
fn a_torn_parquet_file_in_a_complete_run_is_moved_aside_and_recomputed() {
    let work = tempfile::tempdir().expect("tempdir");
    let dir = work.path();
    synth(dir, 3, 0);
    std::fs::write(dir.join("forests.yaml"), forest_spec("forests")).expect("spec");
    ok(&["run", "forests.yaml"], dir);
    let ids = run_ids(dir);
    assert_eq!(ids.len(), 3);
    let before = ok(
        &[
            "query",
            "SELECT \"user\", value FROM experiment_metrics WHERE metric = 'auroc' AND class = 'macro' ORDER BY 1",
            "--format",
            "csv",
        ],
        dir,
    );

    // A crash (or the disk) tore one run's metrics file after it was committed: it keeps its
    // first half only, so its footer is gone.
    let victim = &ids[1];
    let file = dir
        .join("registry/runs")
        .join(victim)
        .join("metrics.parquet");
    let bytes = std::fs::read(&file).expect("read");
    std::fs::write(&file, &bytes[..bytes.len() / 2]).expect("tear it");

    let o = gaitcast(&["run", "forests.yaml"], dir);
    let text = output(&o);
    assert!(o.status.success(), "{text}");
    assert!(
        text.contains(&format!("run {victim}"))
            && text.contains("damaged")
            && text.contains("metrics.parquet"),
        "the damage is said, naming the run and the file: {text}"
    );
    assert!(
        text.contains("1 done"),
        "exactly the damaged run is computed again: {text}"
    );
    assert_eq!(run_ids(dir), ids, "the same three runs, complete again");
    assert_eq!(
        commits(dir, victim),
        2,
        "committed once at first, once after the damage"
    );
    for other in ids.iter().filter(|id| *id != victim) {
        assert_eq!(commits(dir, other), 1, "{other} was not recomputed");
    }
    let aside: Vec<String> = std::fs::read_dir(dir.join("registry/runs"))
        .expect("runs")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(".damaged-"))
        .collect();
    assert_eq!(
        aside.len(),
        1,
        "the damaged folder is kept aside for a look: {aside:?}"
    );
    assert!(aside[0].contains(victim.as_str()));
    // The views read only whole files, and the recomputed run gives the same numbers.
    let after = ok(
        &[
            "query",
            "SELECT \"user\", value FROM experiment_metrics WHERE metric = 'auroc' AND class = 'macro' ORDER BY 1",
            "--format",
            "csv",
        ],
        dir,
    );
    assert_eq!(after, before);
}

#[test]
fn a_torn_last_line_of_the_deployment_log_is_dropped_and_the_rest_kept() {
    let work = tempfile::tempdir().expect("tempdir");
    let dir = work.path();
    std::fs::create_dir_all(dir.join("registry")).expect("mkdir");
    let whole = r#"{"id":1,"suit":"suit-01","model_id":"aaaa","published_at":"2026-01-01T00:00:00Z","outcome":"accepted","detail":null}"#;
    std::fs::write(
        dir.join("registry/deployments.jsonl"),
        format!("{whole}\n{{\"id\":2,\"suit\":\"suit-01\",\"mod"),
    )
    .expect("a log cut mid-append");
    let o = gaitcast(&["registry", "rebuild"], dir);
    let text = output(&o);
    assert!(o.status.success(), "{text}");
    assert!(text.contains("1 deployments"), "{text}");
    assert!(
        text.contains("line 2") && text.contains("cut mid-write"),
        "said: {text}"
    );
    let q = ok(
        &[
            "query",
            "SELECT id, suit, outcome FROM deployments",
            "--format",
            "csv",
        ],
        dir,
    );
    assert_eq!(q, "id,suit,outcome\n1,suit-01,accepted\n");

    // A torn line anywhere but last is not a crash's trace: an error naming the line.
    std::fs::write(
        dir.join("registry/deployments.jsonl"),
        format!("{{\"id\":0,\"su\n{whole}\n"),
    )
    .expect("damaged in the middle");
    let text = fails(&["registry", "rebuild"], dir);
    assert!(
        text.contains("deployments.jsonl") && text.contains("line 1"),
        "{text}"
    );
}

#[test]
fn a_queue_entry_that_cannot_be_planned_is_reported_and_the_others_run() {
    let work = tempfile::tempdir().expect("tempdir");
    let dir = work.path();
    synth(dir, 3, 0);
    std::fs::write(dir.join("broken.yaml"), forest_spec("broken")).expect("spec");
    std::fs::write(dir.join("forests.yaml"), forest_spec("forests")).expect("spec");
    ok(&["queue", "add", "broken.yaml"], dir);
    ok(&["queue", "add", "forests.yaml"], dir);
    // Broken after it was queued.
    std::fs::write(dir.join("broken.yaml"), "name: broken\nmodels: [").expect("break it");
    let o = gaitcast(&["worker"], dir);
    let text = output(&o);
    assert!(
        !o.status.success(),
        "a worker that left an entry undone says so: {text}"
    );
    assert!(
        text.contains("broken.yaml") && text.contains("left in the queue"),
        "{text}"
    );
    assert_eq!(run_ids(dir).len(), 3, "the next entry ran: {text}");
    let q = ok(&["queue", "list"], dir);
    assert!(q.contains("1 queued") && q.contains("broken.yaml"), "{q}");
}

#[test]
fn query_warns_of_a_complete_run_folder_the_catalog_lacks_until_it_is_indexed() {
    let work = tempfile::tempdir().expect("tempdir");
    let dir = work.path();
    common::run_spec(dir, "unindexed", &forest_spec("unindexed"));
    let warned = |dir: &Path| {
        let o = gaitcast(&["query", "SELECT count(*) FROM runs"], dir);
        assert!(o.status.success(), "{}", output(&o));
        String::from_utf8_lossy(&o.stderr).contains("not in the catalog yet")
    };
    assert!(!warned(dir), "every folder is indexed");

    // A complete folder the catalog has not seen, as after a run that finished while the
    // catalog was busy, or one copied in from another machine: here a run of another registry.
    let other = tempfile::tempdir().expect("tempdir");
    let seed1 = forest_spec("elsewhere").replace("seeds: [0]", "seeds: [1]");
    common::run_spec(other.path(), "elsewhere", &seed1);
    let copied = &run_ids(other.path())[0];
    copy_dir(
        &other.path().join("registry/runs").join(copied),
        &dir.join("registry/runs").join(copied),
    );
    let o = gaitcast(&["query", "SELECT count(*) FROM runs"], dir);
    assert!(o.status.success(), "{}", output(&o));
    let (stdout, stderr) = common::text(&o);
    assert!(
        stdout.contains('3'),
        "the catalog holds the first three: {stdout}"
    );
    assert!(
        stderr.contains("1 run folder(s)") && stderr.contains("gaitcast registry index"),
        "{stderr}"
    );

    ok(&["registry", "index"], dir);
    assert!(!warned(dir), "indexed again");
    // The full walk finds nothing more to do, and says so.
    let o = gaitcast(&["registry", "index", "--full"], dir);
    assert!(o.status.success(), "{}", output(&o));
    assert!(
        common::text(&o).0.contains("indexed 0 new runs"),
        "{}",
        output(&o)
    );
}
