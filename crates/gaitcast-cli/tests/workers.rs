//! Two workers on one queue, one of them killed with SIGKILL in the middle of a run: no run is
//! lost and none is committed twice, counted from the execution log (executions, not folders).

mod common;

use common::{bin, ok, synth, tiny_spec};
use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn events(dir: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(dir.join("registry/executions.jsonl"))
        .unwrap_or_default()
        .lines()
        .map(|l| serde_json::from_str(l).expect("every line of the log is whole"))
        .collect()
}

fn worker(dir: &Path) -> Child {
    Command::new(bin())
        .args(["worker"])
        .current_dir(dir)
        .env("RAYON_NUM_THREADS", "1")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start a worker")
}

#[test]
fn a_worker_killed_mid_run_loses_nothing_and_nothing_is_computed_twice() {
    let work = tempfile::tempdir().expect("tempdir");
    let dir = work.path();
    synth(dir, 3, 0);
    std::fs::create_dir_all(dir.join("experiments")).expect("mkdir");
    // Six TCN runs (3 users × 2 seeds) of a few seconds each.
    let spec = tiny_spec("two-workers", None, 120, false).replace("seeds: [0]", "seeds: [0, 1]");
    std::fs::write(dir.join("experiments/two-workers.yaml"), spec).expect("spec");
    ok(&["queue", "add", "experiments/two-workers.yaml"], dir);

    let mut a = worker(dir);
    let mut b = worker(dir);
    // Kill `a` while it is inside a run: it logged the run's start and has not committed it.
    let deadline = Instant::now() + Duration::from_secs(300);
    let victim = loop {
        let log = events(dir);
        let started = log
            .iter()
            .filter(|e| e["event"] == "start" && e["pid"] == a.id())
            .filter_map(|e| e["run_id"].as_str().map(str::to_string))
            .find(|run| {
                !log.iter()
                    .any(|e| e["event"] == "commit" && e["run_id"] == run.as_str())
            });
        if let Some(run) = started {
            break run;
        }
        assert!(
            Instant::now() < deadline,
            "worker a never started a run: {log:?}"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    a.kill().expect("SIGKILL");
    let _ = a.wait();
    assert!(
        b.wait().expect("b ends").success(),
        "the surviving worker ends well"
    );
    // What a killed worker held is taken over by the next worker (its pid is gone on this
    // host), which finishes the queue.
    let mut c = worker(dir);
    assert!(c.wait().expect("c ends").success());

    let log = events(dir);
    let mut commits: BTreeMap<String, usize> = BTreeMap::new();
    for e in &log {
        if e["event"] == "commit" {
            *commits
                .entry(e["run_id"].as_str().expect("id").to_string())
                .or_default() += 1;
        }
    }
    assert_eq!(commits.len(), 6, "no run lost: {commits:?}");
    assert!(
        commits.values().all(|&n| n == 1),
        "none committed twice: {commits:?}"
    );
    assert!(
        !log.iter().any(|e| e["event"] == "commit"
            && e["pid"] == a.id()
            && e["run_id"] == victim.as_str()),
        "the killed worker never committed the run it was in"
    );
    let starts = log
        .iter()
        .filter(|e| e["event"] == "start" && e["run_id"] == victim.as_str())
        .count();
    assert_eq!(
        starts, 2,
        "the interrupted run was started again once, by another worker"
    );
    let runs: Vec<String> = std::fs::read_dir(dir.join("registry/runs"))
        .expect("runs")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        runs.len(),
        6,
        "six complete folders and no staging folder left: {runs:?}"
    );
    let q = ok(
        &[
            "query",
            "SELECT count(*) AS n FROM runs WHERE status = 'done'",
            "--format",
            "csv",
        ],
        dir,
    );
    assert_eq!(q.lines().last(), Some("6"), "{q}");
}
