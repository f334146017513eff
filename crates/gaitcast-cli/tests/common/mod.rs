//! Helpers shared by the binary's end-to-end tests: running `gaitcast`, checking that it
//! succeeded or failed, a synthetic dataset and a seconds-long experiment spec.
// Each test binary uses its own subset of these helpers.
#![allow(dead_code)]

use std::path::Path;
use std::process::{Child, Command, Output, Stdio};

/// The `gaitcast` binary under test.
pub fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_gaitcast")
}

/// Runs `gaitcast args…` in `cwd` and waits for it.
pub fn gaitcast(args: &[&str], cwd: &Path) -> Output {
    Command::new(bin())
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("gaitcast runs")
}

/// A `gaitcast` process running in the background (a suit, a bridge); killed and reaped when
/// dropped, so a failing test leaves no process behind.
pub struct Background(pub Child);

impl Drop for Background {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts `gaitcast args…` in `dir` in the background, its output discarded.
pub fn spawn(args: &[&str], dir: &Path) -> Background {
    Background(
        Command::new(bin())
            .args(args)
            .current_dir(dir)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("gaitcast process"),
    )
}

/// Standard output and standard error, as text.
pub fn text(o: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// Standard output followed by standard error, as one text.
pub fn output(o: &Output) -> String {
    let (stdout, stderr) = text(o);
    format!("{stdout}{stderr}")
}

/// Runs `gaitcast args…`, asserts that it succeeded, and returns its standard output.
pub fn ok(args: &[&str], dir: &Path) -> String {
    let o = gaitcast(args, dir);
    let (stdout, stderr) = text(&o);
    assert!(
        o.status.success(),
        "gaitcast {args:?} failed:\n{stdout}\n{stderr}"
    );
    stdout
}

/// Runs `gaitcast args…`, asserts that it failed, and returns its output and errors.
pub fn fails(args: &[&str], dir: &Path) -> String {
    let o = gaitcast(args, dir);
    let (stdout, stderr) = text(&o);
    assert!(
        !o.status.success(),
        "gaitcast {args:?} should fail:\n{stdout}"
    );
    format!("{stdout}{stderr}")
}

/// `gaitcast data synth` of `users` users with `seed` into `dir/data/synthetic`; its output.
pub fn synth(dir: &Path, users: u32, seed: u64) -> String {
    let (users, seed) = (users.to_string(), seed.to_string());
    ok(
        &[
            "data",
            "synth",
            "--out",
            "data/synthetic",
            "--users",
            &users,
            "--seed",
            &seed,
        ],
        dir,
    )
}

/// A seconds-long cross-validation spec on `data/synthetic`: a tiny TCN that trains
/// `max_steps` steps per epoch and, with `forest`, a four-tree Random Forest.
pub fn tiny_spec(name: &str, description: Option<&str>, max_steps: u32, forest: bool) -> String {
    let description = description
        .map(|d| format!("description: {d}\n"))
        .unwrap_or_default();
    let forest = if forest {
        "  rf:\n    arch: random-forest\n    trees: 4\n"
    } else {
        ""
    };
    format!(
        r#"
name: {name}
{description}dataset: {{ path: data/synthetic, features: [left_thigh_angle, right_thigh_angle] }}
window: {{ target-half: 15 }}
folds: leave-one-user-out
seeds: [0]
models:
  tcn:
    arch: tcn
    channels: [8, 8, 8]
    epochs: 1
    batch: 4
    crop: 128
    max-steps-per-epoch: {max_steps}
    val-users: 0
{forest}protocol: cross-validation
store-predictions: {{ offsets: [0], sequences: first }}
"#
    )
}

/// A seconds-long cross-validation spec named `name` on `data/synthetic`: a four-tree Random
/// Forest only, leave-one-user-out, seed 0.
pub fn forest_spec(name: &str) -> String {
    format!(
        r#"
name: {name}
dataset: {{ path: data/synthetic, features: [left_thigh_angle, right_thigh_angle] }}
window: {{ target-half: 15 }}
folds: leave-one-user-out
seeds: [0]
models:
  rf:
    arch: random-forest
    trees: 4
protocol: cross-validation
"#
    )
}

/// A free TCP port on 127.0.0.1 (bound, read, released).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .expect("bind")
        .local_addr()
        .expect("addr")
        .port()
}

/// `gaitcast query sql --format csv` in `dir`, asserted to succeed; its output.
pub fn csv(sql: &str, dir: &Path) -> String {
    ok(&["query", sql, "--format", "csv"], dir)
}

/// The ids of the registry's models in `dir`, in order.
pub fn model_ids(dir: &Path) -> Vec<String> {
    csv("SELECT model_id FROM models ORDER BY 1", dir)
        .lines()
        .skip(1)
        .map(str::to_string)
        .collect()
}

/// Synthesizes 3 users (seed 2) into `dir`, writes `experiments/<name>.yaml` as the tiny
/// TCN-only spec and runs it: a registry with three small trained models.
pub fn run_tiny(dir: &Path, name: &str) {
    run_spec(dir, name, &tiny_spec(name, None, 2, false));
}

/// Synthesizes 3 users (seed 2) into `dir`, writes `spec` as `experiments/<name>.yaml` and runs
/// it, asserted to succeed.
pub fn run_spec(dir: &Path, name: &str, spec: &str) {
    synth(dir, 3, 2);
    std::fs::create_dir_all(dir.join("experiments")).expect("mkdir");
    let path = format!("experiments/{name}.yaml");
    std::fs::write(dir.join(&path), spec).expect("spec");
    ok(&["run", &path], dir);
}
