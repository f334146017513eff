//! Helpers shared by the binary's end-to-end tests.

use std::path::Path;
use std::process::{Command, Output};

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

/// Standard output and standard error, as text.
#[allow(dead_code)] // each test binary uses its own subset of these helpers
pub fn text(o: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}
