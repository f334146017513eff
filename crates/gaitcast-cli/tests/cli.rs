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
    let out = common::synth(dir.path(), 2, 3);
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
fn a_malformed_file_fails_the_import_by_name_and_line_and_a_cut_recording_keeps_its_rows() {
    let text_in =
        std::fs::read_to_string(hugadb().join("HuGaDB_v1_various_01_06.txt")).expect("read");
    let upto = |lines: usize| -> usize {
        text_in
            .split_inclusive('\n')
            .take(lines)
            .map(str::len)
            .sum::<usize>()
    };
    let cut = upto(10) + 9;
    let import = |content: &str| {
        let src = tempfile::tempdir().expect("temp dir");
        std::fs::copy(
            hugadb().join("HuGaDB_v1_various_01_04.txt"),
            src.path().join("HuGaDB_v1_various_01_04.txt"),
        )
        .expect("copy");
        std::fs::write(src.path().join("HuGaDB_v1_various_01_06.txt"), content).expect("write");
        let work = tempfile::tempdir().expect("temp dir");
        let srcs = src.path().to_string_lossy().to_string();
        let o = gaitcast(
            &["data", "import", "hugadb", &srcs, "--out", "data/h"],
            work.path(),
        );
        let verify = gaitcast(&["data", "verify", "data/h"], work.path());
        assert!(verify.status.success(), "{:?}", text(&verify));
        let manifest =
            std::fs::read_to_string(work.path().join("data/h/manifest.yaml")).expect("manifest");
        (o, manifest)
    };
    // Line 11 cut short with rows after it: a malformed interior row rejects its file, names
    // file and line, and the other file is kept.
    let (o, _) = import(&format!("{}\n{}", &text_in[..cut], &text_in[upto(11)..]));
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(1), "{out}\n{err}");
    assert!(err.contains("HuGaDB_v1_various_01_06.txt:11:"), "{err}");
    assert!(
        out.contains("imported 1 sequences") && out.contains("1 files rejected"),
        "{out}"
    );
    // The same file cut mid-write at line 11 (a recording that stopped): the partial last line
    // is dropped with a finding, the complete rows before it are kept.
    let (o, manifest) = import(&text_in[..cut]);
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(0), "{out}\n{err}");
    assert!(
        out.contains("imported 2 sequences") && out.contains("0 files rejected"),
        "{out}"
    );
    assert!(manifest.contains("truncated-last-line"), "{manifest}");
}

#[test]
fn describe_of_a_missing_dataset_names_the_path() {
    let work = tempfile::tempdir().expect("temp dir");
    let o = gaitcast(&["data", "describe", "data/nothing"], work.path());
    let (_, err) = text(&o);
    assert!(!o.status.success());
    assert!(err.contains("data/nothing/manifest.yaml"), "{err}");
}

#[test]
fn a_nan_or_negative_timeout_is_refused_by_name_not_a_panic() {
    let dir = tempfile::tempdir().expect("tempdir");
    for bad in ["NaN", "-1", "inf", "1e9", "soon"] {
        let flag = format!("--timeout={bad}");
        let o = common::gaitcast(&["suits", "--live", &flag], dir.path());
        let (_, stderr) = common::text(&o);
        assert_eq!(o.status.code(), Some(2), "{bad}: {stderr}");
        assert!(
            stderr.contains("--timeout") && stderr.contains(bad),
            "{bad}: {stderr}"
        );
        assert!(!stderr.contains("panicked"), "{bad}: {stderr}");
    }
}
