//! What `gaitcast run` shows while it works. Piped (as here, in CI and in logs) it writes plain
//! lines without escape codes: a start line and the epochs of each run, and exactly one summary
//! line per finished run (run id prefix, model, user, seed, epochs, AUROC at 0, wall time,
//! learned or NOT learned as the registry records it), with `--jobs 2` too. `--progress
//! always` draws the bars on standard error and keeps the same summary lines on standard
//! output. The plain output of a forest-only experiment is an insta snapshot, times and run
//! ids redacted.

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use common::{csv, forest_spec, gaitcast, synth, text, tiny_spec};

/// Seeded data and `experiments/<name>.yaml` (a tiny TCN and a four-tree forest, three users:
/// six runs of a few seconds).
fn workspace(name: &str) -> (tempfile::TempDir, String) {
    let dir = tempfile::tempdir().expect("temp dir");
    synth(dir.path(), 3, 0);
    std::fs::create_dir_all(dir.path().join("experiments")).expect("mkdir");
    let spec = format!("experiments/{name}.yaml");
    std::fs::write(dir.path().join(&spec), tiny_spec(name, None, 2, true)).expect("spec");
    (dir, spec)
}

/// A run as the registry has it.
#[derive(Debug)]
struct Run {
    model: String,
    user: String,
    /// The fit check's verdict (`fits.learned`).
    learned: bool,
}

/// Every run of the registry under `dir`, by id.
fn runs(dir: &Path) -> BTreeMap<String, Run> {
    let out = csv(
        "SELECT r.run_id, r.model, r.\"user\", f.learned FROM runs AS r JOIN fits AS f \
         USING (run_id) ORDER BY r.run_id",
        dir,
    );
    out.lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            assert_eq!(f.len(), 4, "{l}");
            (
                f[0].to_string(),
                Run {
                    model: f[1].to_string(),
                    user: f[2].to_string(),
                    learned: f[3] == "true",
                },
            )
        })
        .collect()
}

/// The summary lines of finished runs: `[k/n] done <id prefix> …`.
fn summaries(stdout: &str) -> Vec<&str> {
    stdout
        .lines()
        .filter(|l| l.starts_with('[') && l.contains("] done "))
        .collect()
}

/// Each run of the registry has exactly one summary line, and it says what the registry says.
fn each_run_summarized_once(stdout: &str, dir: &Path) {
    let runs = runs(dir);
    assert_eq!(runs.len(), 6, "{runs:?}");
    let lines = summaries(stdout);
    assert_eq!(lines.len(), runs.len(), "{stdout}");
    for (id, run) in &runs {
        let prefix = format!("] done {} ", &id[..8]);
        let mine: Vec<&&str> = lines.iter().filter(|l| l.contains(&prefix)).collect();
        assert_eq!(mine.len(), 1, "run {id}: {stdout}");
        let line = mine[0];
        assert!(
            line.contains(&format!(" {} user {} seed 0:", run.model, run.user)),
            "{line}"
        );
        assert!(line.contains("AUROC@0 0."), "{line}");
        assert!(line.contains(" s"), "{line}");
        if run.model == "tcn" {
            assert!(line.contains("1 epoch,"), "{line}");
            let verdict = if run.learned {
                ", learned"
            } else {
                ", NOT learned ("
            };
            assert!(
                line.contains(verdict),
                "{id} learned={}: {line}",
                run.learned
            );
        } else {
            assert!(
                !line.contains("epoch") && !line.contains("learned"),
                "{line}"
            );
        }
    }
    // The counter runs 1..=n, each once.
    let mut counters: Vec<&str> = lines.iter().filter_map(|l| l.split(']').next()).collect();
    counters.sort_unstable();
    let expected: Vec<String> = (1..=6).map(|k| format!("[{k}/6")).collect();
    assert_eq!(counters, expected, "{stdout}");
}

#[test]
fn piped_output_is_plain_lines_with_one_summary_per_run() {
    let (dir, spec) = workspace("plain");
    let o = gaitcast(&["run", &spec], dir.path());
    let (stdout, stderr) = text(&o);
    assert!(o.status.success(), "{stdout}\n{stderr}");
    assert!(
        !stdout.contains('\x1b') && !stderr.contains('\x1b'),
        "no escape codes in a pipe:\n{stdout}\n{stderr}"
    );
    each_run_summarized_once(&stdout, dir.path());
    // Today's lines stay: a start line per run and the TCNs' epochs.
    let starts = stdout
        .lines()
        .filter(|l| l.starts_with('[') && l.ends_with('…'))
        .count();
    assert_eq!(starts, 6, "{stdout}");
    let epochs = stdout
        .lines()
        .filter(|l| l.trim_start().starts_with("tcn user ") && l.contains(": epoch 1/1 loss "))
        .count();
    assert_eq!(epochs, 3, "{stdout}");
    // `--progress never` is the same plain output, and a second run computes nothing.
    let again = gaitcast(&["run", &spec, "--progress", "never"], dir.path());
    let (stdout, stderr) = text(&again);
    assert!(again.status.success(), "{stdout}\n{stderr}");
    assert!(summaries(&stdout).is_empty(), "{stdout}");
    assert!(stdout.contains("0 runs executed"), "{stdout}");
}

#[test]
fn two_jobs_summarize_each_run_exactly_once() {
    let (dir, spec) = workspace("jobs");
    let o = gaitcast(&["run", &spec, "--jobs", "2"], dir.path());
    let (stdout, stderr) = text(&o);
    assert!(o.status.success(), "{stdout}\n{stderr}");
    each_run_summarized_once(&stdout, dir.path());
}

#[test]
fn forced_bars_draw_on_stderr_and_keep_the_summary_lines_on_stdout() {
    let (dir, spec) = workspace("bars");
    let o = gaitcast(
        &["--progress", "always", "run", &spec, "--jobs", "2"],
        dir.path(),
    );
    let (stdout, stderr) = text(&o);
    assert!(o.status.success(), "{stdout}\n{stderr}");
    each_run_summarized_once(&stdout, dir.path());
    assert!(!stdout.contains('\x1b'), "summaries are plain: {stdout}");
    // The bars replace the start and epoch lines.
    assert!(!stdout.contains(": epoch 1/1"), "{stdout}");
    assert!(stderr.contains('\x1b'), "bars move the cursor: {stderr:?}");
    assert!(stderr.contains("runs, "), "the overall bar: {stderr:?}");
}

#[test]
fn plain_run_output_snapshot() {
    let dir = tempfile::tempdir().expect("temp dir");
    synth(dir.path(), 3, 1);
    std::fs::create_dir_all(dir.path().join("experiments")).expect("mkdir");
    std::fs::write(
        dir.path().join("experiments/forest.yaml"),
        forest_spec("forest"),
    )
    .expect("spec");
    let o = gaitcast(&["run", "experiments/forest.yaml"], dir.path());
    let (stdout, stderr) = text(&o);
    assert!(o.status.success(), "{stdout}\n{stderr}");
    assert_eq!(stderr, "", "nothing on stderr");
    let mut settings = insta::Settings::clone_current();
    settings.set_prepend_module_to_snapshot(false);
    // Run ids hash the code version; wall times and ETAs vary.
    settings.add_filter(r"\b[0-9a-f]{16}\b", "[run id]");
    settings.add_filter(r"\b[0-9a-f]{8} rf\b", "[id] rf");
    settings.add_filter(r"\d+\.\d s\b", "[t] s");
    settings.add_filter(r"\(ETA [0-9hms]+\)", "(ETA [t])");
    settings.bind(|| insta::assert_snapshot!("run_plain", stdout));
}
