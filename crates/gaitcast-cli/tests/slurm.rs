//! The Slurm executor against a real single-node Slurm cluster (`.ci/slurm.sh` starts munged,
//! slurmctld and slurmd in a temporary folder and this test stops them by their pids).
//!
//! A small synthetic sweep is submitted as a job array with a throttle of one task at a time,
//! cancelled while most tasks still wait, and submitted again: the second submission holds
//! exactly the runs the first did not finish, every run ends done, and the execution log shows
//! each run committed exactly once.
//!
//! Where Slurm cannot start (not installed and no root to install it) the test says why and
//! passes, unless `GAITCAST_REQUIRE_SLURM=1` (CI sets it), where it fails.

mod common;

use common::{synth, text, tiny_spec};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

struct Cluster {
    dir: tempfile::TempDir,
    conf: PathBuf,
}

fn script() -> PathBuf {
    std::path::PathBuf::from(
        std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_else(|| env!("CARGO_MANIFEST_DIR").into()),
    )
    .join("../../.ci/slurm.sh")
}

impl Cluster {
    /// Starts one; `Err(reason)` when Slurm cannot start here.
    fn start() -> Result<Self, String> {
        let dir = tempfile::Builder::new()
            .prefix("gaitcast-slurm-")
            .tempdir()
            .map_err(|e| e.to_string())?;
        let out = Command::new("bash")
            .arg(script())
            .arg("up")
            .arg(dir.path())
            .output()
            .map_err(|e| format!("bash .ci/slurm.sh: {e}"))?;
        let (stdout, stderr) = (
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        );
        if !out.status.success() {
            // Stop whatever did start before reporting.
            let _ = Command::new("bash")
                .arg(script())
                .arg("down")
                .arg(dir.path())
                .output();
            return Err(format!("{}{}", stdout.trim(), stderr.trim()));
        }
        Ok(Self {
            conf: dir.path().join("slurm.conf"),
            dir,
        })
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = Command::new("bash")
            .arg(script())
            .arg("down")
            .arg(self.dir.path())
            .output();
    }
}

fn gaitcast(cluster: &Cluster, args: &[&str], cwd: &Path) -> Output {
    Command::new(common::bin())
        .args(args)
        .current_dir(cwd)
        .env("SLURM_CONF", &cluster.conf)
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .expect("gaitcast runs")
}

fn ok(cluster: &Cluster, args: &[&str], cwd: &Path) -> String {
    let o = gaitcast(cluster, args, cwd);
    let (stdout, stderr) = text(&o);
    assert!(
        o.status.success(),
        "gaitcast {args:?} failed:\n{stdout}\n{stderr}"
    );
    stdout
}

/// `gaitcast status`'s lines: run id → (state, scheduler state).
fn status(cluster: &Cluster, dir: &Path) -> BTreeMap<String, (String, String)> {
    let o = gaitcast(cluster, &["status", "sweep.yaml"], dir);
    let (stdout, _) = text(&o);
    stdout
        .lines()
        .skip(1)
        .filter_map(|l| {
            let cells: Vec<&str> = l.split_whitespace().collect();
            (cells.len() >= 6 && cells[0].len() == 16).then(|| {
                (
                    cells[0].to_string(),
                    (cells[3].to_string(), cells[4].to_string()),
                )
            })
        })
        .collect()
}

/// Waits until no task of the experiment is pending or running in the scheduler.
fn settle(cluster: &Cluster, dir: &Path) -> BTreeMap<String, (String, String)> {
    let clock = Instant::now();
    loop {
        let lines = status(cluster, dir);
        let live = lines.values().any(|(_, sched)| {
            matches!(
                sched.as_str(),
                "PENDING" | "RUNNING" | "CONFIGURING" | "COMPLETING"
            )
        });
        if !live {
            return lines;
        }
        assert!(
            clock.elapsed() < Duration::from_secs(300),
            "the Slurm tasks did not finish in 5 minutes: {lines:?}"
        );
        std::thread::sleep(Duration::from_millis(500));
    }
}

/// Twelve runs (a tiny TCN and a four-tree forest, 3 users × 2 seeds) with per-model resources.
fn sweep() -> String {
    tiny_spec("sweep", None, 2, true).replace("seeds: [0]", "seeds: [0, 1]")
        + "resources:\n  tcn: { mem-mb: 600, time-min: 7 }\n  rf: { time-min: 3 }\n"
}

/// `sweep.yaml` with successive halving: a tiny TCN at four learning rates, 3 users, 4 epochs;
/// rungs at 1 and 2 epochs leave one variant per fold.
fn halving_sweep() -> String {
    tiny_spec("sweep", None, 2, false)
        .replace("epochs: 1", "epochs: 4\n    patience: 10")
        .replace("val-users: 0", "val-users: 1")
        .replace(
            "protocol: cross-validation",
            "sweep:\n  grid:\n    tcn.lr: [0.0003, 0.001, 0.003, 0.01]\n  halving: { min-epochs: 1 }\nprotocol: cross-validation",
        )
}

/// `gaitcast run sweep.yaml --executor slurm` with `extra` flags; its output.
fn submit(cluster: &Cluster, dir: &Path, extra: &[&str]) -> String {
    let mut args = vec!["run", "sweep.yaml", "--executor", "slurm"];
    args.extend_from_slice(extra);
    ok(cluster, &args, dir)
}

fn manifests(dir: &Path) -> Vec<serde_json::Value> {
    let mut out: Vec<(String, serde_json::Value)> = std::fs::read_dir(dir.join("registry/slurm"))
        .expect("submissions")
        .map(|e| {
            let path = e.expect("entry").path().join("manifest.json");
            let json: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(&path).expect("manifest"))
                    .expect("json");
            (
                json["submitted_at"]
                    .as_str()
                    .unwrap_or_default()
                    .to_string(),
                json,
            )
        })
        .collect();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out.into_iter().map(|(_, j)| j).collect()
}

fn runs_of(manifest: &serde_json::Value) -> Vec<String> {
    manifest["runs"]
        .as_array()
        .expect("runs")
        .iter()
        .map(|r| r.as_str().expect("id").to_string())
        .collect()
}

#[test]
fn a_sweep_runs_as_a_job_array_cancels_and_resubmits_only_what_is_missing() {
    let cluster = match Cluster::start() {
        Ok(c) => c,
        Err(why) => {
            assert!(
                std::env::var("GAITCAST_REQUIRE_SLURM").as_deref() != Ok("1"),
                "GAITCAST_REQUIRE_SLURM=1 but Slurm could not start: {why}"
            );
            eprintln!(
                "SKIPPED: Slurm could not start here, so the Slurm executor was not tested: {why}"
            );
            return;
        }
    };
    let work = tempfile::tempdir().expect("tempdir");
    let dir = work.path();
    synth(dir, 3, 0);
    std::fs::write(dir.join("sweep.yaml"), sweep()).expect("spec");

    // First submission, one task at a time, cancelled almost at once.
    let out = submit(
        &cluster,
        dir,
        &["--throttle", "1", "--mem-mb", "400", "--time-min", "5"],
    );
    assert!(
        out.contains("submitted job") && out.contains("12 array tasks"),
        "{out}"
    );
    let first = manifests(dir);
    assert_eq!(first.len(), 1);
    assert_eq!(runs_of(&first[0]).len(), 12);
    // Flags win over the spec's `resources:`.
    assert_eq!(first[0]["resources"]["mem_mb"], 400, "{}", first[0]);
    assert_eq!(first[0]["resources"]["time_min"], 5, "{}", first[0]);
    // Cancel once the first run is done (one task at a time: the rest still wait).
    let clock = Instant::now();
    while !status(&cluster, dir)
        .values()
        .any(|(state, _)| state == "done")
    {
        assert!(
            clock.elapsed() < Duration::from_secs(180),
            "no task finished in 3 minutes"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    let out = ok(&cluster, &["cancel", "sweep"], dir);
    assert!(out.contains("cancelled job"), "{out}");
    let after_cancel = settle(&cluster, dir);
    assert_eq!(after_cancel.len(), 12, "{after_cancel:?}");
    let done_first: Vec<&String> = after_cancel
        .iter()
        .filter(|(_, (s, _))| s == "done")
        .map(|(id, _)| id)
        .collect();
    assert!(
        !done_first.is_empty() && done_first.len() < 12,
        "the cancel came after the first run and before the last: {after_cancel:?}"
    );
    assert!(
        after_cancel.values().any(|(_, sched)| sched == "CANCELLED"),
        "the scheduler shows cancelled tasks: {after_cancel:?}"
    );
    assert!(
        after_cancel
            .values()
            .all(|(state, _)| state == "done" || state == "pending"),
        "a cancelled task leaves its run pending (retried), never half-written: {after_cancel:?}"
    );

    // Second submission: only the runs that are not done.
    let out = submit(&cluster, dir, &["--mem-mb", "400"]);
    assert!(out.contains("submitted job"), "{out}");
    let both = manifests(dir);
    assert_eq!(both.len(), 2);
    assert_eq!(both[1]["resources"]["mem_mb"], 400, "flag: {}", both[1]);
    // Without --time-min the spec's per-model times apply (tcn 7, rf 3; the largest of the
    // models submitted), never the architecture defaults (60 / 30).
    let minutes = both[1]["resources"]["time_min"].as_u64().expect("time");
    assert!(minutes == 7 || minutes == 3, "{}", both[1]);
    let resubmitted = runs_of(&both[1]);
    let mut expected: Vec<String> = after_cancel
        .iter()
        .filter(|(_, (s, _))| s != "done")
        .map(|(id, _)| id.clone())
        .collect();
    let mut got = resubmitted.clone();
    expected.sort();
    got.sort();
    assert_eq!(got, expected, "nothing finished is ever resubmitted");

    let end = settle(&cluster, dir);
    // For the CI log: what a user sees.
    let shown = gaitcast(&cluster, &["status", "sweep.yaml"], dir);
    println!("{}", text(&shown).0);
    assert!(
        end.values().all(|(s, _)| s == "done"),
        "every run done: {end:?}"
    );
    let out = submit(&cluster, dir, &[]);
    assert!(out.contains("nothing to submit"), "{out}");

    // Each run committed exactly once (executions, not folders).
    let log =
        std::fs::read_to_string(dir.join("registry/executions.jsonl")).expect("execution log");
    let mut commits: BTreeMap<String, usize> = BTreeMap::new();
    for line in log.lines() {
        let event: serde_json::Value = serde_json::from_str(line).expect("a whole json line");
        if event["event"] == "commit" {
            *commits
                .entry(event["run_id"].as_str().expect("id").to_string())
                .or_default() += 1;
        }
    }
    assert_eq!(commits.len(), 12, "{commits:?}");
    assert!(commits.values().all(|&n| n == 1), "{commits:?}");
    // The catalog knows every run (indexed by its task, or by the next open).
    let q = ok(
        &cluster,
        &[
            "query",
            "SELECT count(*) AS n FROM runs WHERE status = 'done'",
            "--format",
            "csv",
        ],
        dir,
    );
    assert_eq!(q.lines().last(), Some("12"), "{q}");
    // Every task wrote its log where the submission says.
    let logs = std::fs::read_dir(dir.join("registry/slurm"))
        .expect("submissions")
        .map(|e| {
            std::fs::read_dir(e.expect("entry").path().join("logs"))
                .expect("logs")
                .count()
        })
        .sum::<usize>();
    assert!(logs >= 12, "{logs} task logs");

    // Successive halving on the cluster: the rungs train in the submitting process, and the
    // survivors run as array tasks, continuing from their rung checkpoints.
    let halving = tempfile::tempdir().expect("tempdir");
    let h = halving.path();
    synth(h, 3, 0);
    std::fs::write(h.join("sweep.yaml"), halving_sweep()).expect("spec");
    let out = submit(&cluster, h, &["--mem-mb", "400", "--time-min", "5"]);
    assert!(
        out.contains("submitted job") && out.contains("(3 array tasks;"),
        "one survivor per fold: {out}"
    );
    let end = settle(&cluster, h);
    let count = |state: &str| end.values().filter(|(s, _)| s == state).count();
    assert_eq!((count("done"), count("stopped")), (3, 9), "{end:?}");
    let out = submit(&cluster, h, &[]);
    assert!(out.contains("nothing to submit"), "{out}");
}
