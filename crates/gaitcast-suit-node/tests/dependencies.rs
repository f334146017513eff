//! The suit program's dependency graph: what a suit's image links.
//!
//! `cargo metadata` resolves the workspace; from this crate's node, only normal dependencies
//! are followed (dev- and build-dependencies never reach the binary). A suit must carry no
//! database and no experiment runner.

use std::collections::{BTreeSet, HashMap};
use std::process::Command;

use serde_json::Value;

/// Packages a suit's binary must not link.
const FORBIDDEN: [&str; 4] = [
    "duckdb",
    "libduckdb-sys",
    "gaitcast-registry",
    "gaitcast-runner",
];

fn metadata() -> Value {
    // The running checkout's manifest (a test binary built in another checkout of a shared
    // target still reads this one).
    let manifest = std::path::PathBuf::from(
        std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_else(|| env!("CARGO_MANIFEST_DIR").into()),
    )
    .join("Cargo.toml");
    let run = |offline: bool| {
        let mut cmd = Command::new(env!("CARGO"));
        cmd.args(["metadata", "--format-version", "1"]);
        if offline {
            cmd.arg("--offline");
        }
        cmd.arg("--manifest-path")
            .arg(&manifest)
            .output()
            .expect("run cargo metadata")
    };
    // Offline first (no network in the common case); `cargo metadata` needs the manifests of
    // every platform's packages, and a build only downloads the host's, so a fresh cache may lack
    // some (e.g. android_system_properties): then ask the registry once.
    let mut out = run(true);
    if !out.status.success() {
        out = run(false);
    }
    assert!(
        out.status.success(),
        "cargo metadata failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("metadata JSON")
}

/// The names of every package `root` links through normal dependencies, `root` included.
fn normal_closure(meta: &Value, root: &str) -> BTreeSet<String> {
    let name_of: HashMap<&str, &str> = meta["packages"]
        .as_array()
        .expect("packages")
        .iter()
        .map(|p| {
            (
                p["id"].as_str().expect("id"),
                p["name"].as_str().expect("name"),
            )
        })
        .collect();
    let nodes: HashMap<&str, &Value> = meta["resolve"]["nodes"]
        .as_array()
        .expect("resolve.nodes")
        .iter()
        .map(|n| (n["id"].as_str().expect("id"), n))
        .collect();
    let start = name_of
        .iter()
        .find(|(_, name)| **name == root)
        .map(|(id, _)| *id)
        .unwrap_or_else(|| panic!("{root} is not in the workspace"));
    let mut seen = BTreeSet::new();
    let mut todo = vec![start];
    while let Some(id) = todo.pop() {
        if !seen.insert(id) {
            continue;
        }
        for dep in nodes[id]["deps"].as_array().expect("deps") {
            let normal = dep["dep_kinds"]
                .as_array()
                .expect("dep_kinds")
                .iter()
                .any(|k| k["kind"].is_null());
            if normal {
                todo.push(dep["pkg"].as_str().expect("pkg"));
            }
        }
    }
    seen.iter().map(|id| name_of[id].to_string()).collect()
}

#[test]
fn the_suit_binary_links_neither_duckdb_nor_the_registry_nor_the_runner() {
    let meta = metadata();
    let suit = normal_closure(&meta, "gaitcast-suit-node");
    // What it needs is there: the bridge, the pure bundle crate, the pipeline, zenoh.
    for needed in [
        "gaitcast-bridge",
        "gaitcast-bundle",
        "gaitcast-suit",
        "zenoh",
    ] {
        assert!(suit.contains(needed), "{needed} missing from {suit:?}");
    }
    for forbidden in FORBIDDEN {
        assert!(
            !suit.contains(forbidden),
            "the suit binary links {forbidden}"
        );
    }
    // The check can fail: the lab's binary does link the database and the runner.
    let lab = normal_closure(&meta, "gaitcast-cli");
    for linked in FORBIDDEN {
        assert!(lab.contains(linked), "gaitcast-cli should link {linked}");
    }
}

#[test]
fn the_bundle_crate_knows_no_network_and_no_database() {
    let bundle = normal_closure(&metadata(), "gaitcast-bundle");
    assert!(bundle.contains("ed25519-dalek") && bundle.contains("gaitcast-models"));
    for forbidden in FORBIDDEN.iter().chain(&["zenoh", "gaitcast-bridge"]) {
        assert!(
            !bundle.contains(*forbidden),
            "gaitcast-bundle links {forbidden}"
        );
    }
}
