//! The `gaitcast` binary end to end: data synth, import, describe, verify.

mod common;

use common::{gaitcast, text};
use std::path::PathBuf;

fn hugadb() -> PathBuf {
    std::env::var("GAITCAST_HUGADB")
        .map(PathBuf::from)
        .unwrap_or_else(|_| {
            PathBuf::from(
                std::env::var_os("CARGO_MANIFEST_DIR")
                    .unwrap_or_else(|| env!("CARGO_MANIFEST_DIR").into()),
            )
            .join("../../../shared/datasets/hugadb-v1")
        })
}

#[test]
fn synth_then_describe_prints_per_user_durations() {
    let dir = tempfile::tempdir().expect("temp dir");
    let o = gaitcast(
        &[
            "data",
            "synth",
            "--out",
            "data/synthetic",
            "--users",
            "2",
            "--seed",
            "3",
        ],
        dir.path(),
    );
    let (out, err) = text(&o);
    assert!(o.status.success(), "{out}\n{err}");
    assert!(out.contains("generated 12 sequences of 2 users"), "{out}");
    let o = gaitcast(&["data", "describe", "data/synthetic"], dir.path());
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    for needle in [
        "u01",
        "u02",
        "SYNTHETIC",
        "left_thigh_angle [deg]",
        "Quality findings: 0",
        "SA",
        "LG",
        "SD",
    ] {
        assert!(out.contains(needle), "missing {needle:?} in\n{out}");
    }
    let o = gaitcast(&["data", "verify", "data/synthetic"], dir.path());
    assert!(o.status.success(), "{:?}", text(&o));
}

#[test]
fn import_then_describe_reports_the_gyro_defect() {
    let src = tempfile::tempdir().expect("temp dir");
    for f in ["HuGaDB_v1_various_01_04.txt", "HuGaDB_v1_various_03_00.txt"] {
        std::fs::copy(hugadb().join(f), src.path().join(f)).expect("copy a real file");
    }
    let work = tempfile::tempdir().expect("temp dir");
    let srcs = src.path().to_string_lossy().to_string();
    let o = gaitcast(
        &["data", "import", "hugadb", &srcs, "--out", "data/hugadb-v1"],
        work.path(),
    );
    let (out, err) = text(&o);
    assert!(o.status.success(), "{out}\n{err}");
    assert!(out.contains("imported 2 sequences of 2 users"), "{out}");
    let o = gaitcast(&["data", "describe", "data/hugadb-v1"], work.path());
    let (out, _) = text(&o);
    assert!(out.contains("Quality findings: 1"), "{out}");
    assert!(
        out.contains("p03-various-00")
            && out.contains("gyro-amplified")
            && out.contains("gyro-rescaled"),
        "{out}"
    );
    assert!(out.contains("p01") && out.contains("p03"), "{out}");
}

#[test]
fn a_truncated_file_fails_the_import_by_name_and_line_and_keeps_the_rest() {
    let src = tempfile::tempdir().expect("temp dir");
    std::fs::copy(
        hugadb().join("HuGaDB_v1_various_01_04.txt"),
        src.path().join("HuGaDB_v1_various_01_04.txt"),
    )
    .expect("copy");
    let text_in =
        std::fs::read_to_string(hugadb().join("HuGaDB_v1_various_01_06.txt")).expect("read");
    let cut: usize = text_in
        .split_inclusive('\n')
        .take(10)
        .map(str::len)
        .sum::<usize>()
        + 9;
    std::fs::write(
        src.path().join("HuGaDB_v1_various_01_06.txt"),
        &text_in[..cut],
    )
    .expect("write");
    let work = tempfile::tempdir().expect("temp dir");
    let srcs = src.path().to_string_lossy().to_string();
    let o = gaitcast(
        &["data", "import", "hugadb", &srcs, "--out", "data/h"],
        work.path(),
    );
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(1), "{out}\n{err}");
    assert!(err.contains("HuGaDB_v1_various_01_06.txt:11:"), "{err}");
    assert!(
        out.contains("imported 1 sequences") && out.contains("1 files rejected"),
        "{out}"
    );
    let o = gaitcast(&["data", "verify", "data/h"], work.path());
    assert!(o.status.success(), "{:?}", text(&o));
}

#[test]
fn describe_of_a_missing_dataset_names_the_path() {
    let work = tempfile::tempdir().expect("temp dir");
    let o = gaitcast(&["data", "describe", "data/nothing"], work.path());
    let (_, err) = text(&o);
    assert!(!o.status.success());
    assert!(err.contains("data/nothing/manifest.yaml"), "{err}");
}
