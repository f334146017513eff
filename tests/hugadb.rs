//! The HuGaDB importer on the real recordings in `../shared/datasets/hugadb-v1`.

use gaitcast_data::hugadb::{self, ImportOptions, LEFT_THIGH, RIGHT_THIGH};
use gaitcast_data::{Class, Dataset, Label};
use gaitcast_suite::{hugadb_counts, hugadb_dir};
use std::path::Path;

fn raw(name: &str) -> hugadb::RawFile {
    hugadb::parse_file(&hugadb_dir().join(name)).expect("real file parses")
}

#[test]
fn raw_counts_per_file_and_label_equal_files_tsv() {
    let expected = hugadb_counts().expect("files.tsv");
    assert_eq!(expected.len(), 143);
    for (file, n) in &expected {
        let counts = raw(file).label_counts();
        let total: usize = counts.values().sum();
        assert_eq!(total, n[0], "{file}: samples");
        for (code, want) in [(1u16, n[1]), (3, n[2]), (4, n[3]), (8, n[4])] {
            assert_eq!(
                counts.get(&code).copied().unwrap_or(0),
                want,
                "{file}: label {code}"
            );
        }
    }
}

#[test]
fn gyro_defect_detector_on_affected_and_clean_files() {
    let t = ImportOptions::default().amplified_p99_lsb;
    // (file, right thigh defective, left thigh defective), from upstream's report and the data.
    let cases = [
        ("HuGaDB_v1_various_01_04.txt", false, false),
        ("HuGaDB_v1_various_07_10.txt", false, false),
        ("HuGaDB_v1_various_03_00.txt", true, false),
        ("HuGaDB_v1_various_04_04.txt", true, true),
        ("HuGaDB_v1_various_18_00.txt", false, true),
        // Amplified without a single clipped sample: the percentile test catches it.
        ("HuGaDB_v1_various_09_05.txt", true, true),
        ("HuGaDB_v1_various_12_09.txt", true, true),
    ];
    for (file, right, left) in cases {
        let r = raw(file);
        let rc = hugadb::check_gyro(&r, RIGHT_THIGH, t);
        let lc = hugadb::check_gyro(&r, LEFT_THIGH, t);
        assert_eq!(rc.defective(), right, "{file} right thigh: {rc:?}");
        assert_eq!(lc.defective(), left, "{file} left thigh: {lc:?}");
    }
    let r = raw("HuGaDB_v1_various_09_05.txt");
    let rc = hugadb::check_gyro(&r, RIGHT_THIGH, t);
    assert!(rc.amplified && rc.clipped_samples == 0, "{rc:?}");
}

/// The evidence for the sagittal axis, kept as a test: over every clean thigh sensor, gyro y
/// carries the most angular-rate power on stairs, and its integral tracks the accelerometer's
/// x–z tilt with a consistent sign, while gyro x and z do not.
#[test]
fn sagittal_axis_is_y() {
    let t = ImportOptions::default().amplified_p99_lsb;
    let mut std_per_axis: [Vec<f64>; 3] = Default::default();
    let mut corr_per_axis: [Vec<f64>; 3] = Default::default();
    for (file, _) in hugadb_counts().expect("files.tsv") {
        let r = raw(&file);
        for base in [RIGHT_THIGH, LEFT_THIGH] {
            if hugadb::check_gyro(&r, base, t).defective() {
                continue;
            }
            if let Some(e) = hugadb::axis_evidence(&r, base, 60.0) {
                for k in 0..3 {
                    std_per_axis[k].push(e.stair_gyro_std[k]);
                    corr_per_axis[k].push(e.tilt_correlation[k]);
                }
            }
        }
    }
    let n = std_per_axis[0].len();
    assert!(n > 100, "only {n} clean sensors");
    let median = |v: &[f64]| {
        let mut v = v.to_vec();
        v.sort_by(|a, b| a.total_cmp(b));
        v[v.len() / 2]
    };
    let stair: Vec<f64> = std_per_axis.iter().map(|v| median(v)).collect();
    let corr: Vec<f64> = corr_per_axis.iter().map(|v| median(v)).collect();
    let y_positive = corr_per_axis[1].iter().filter(|c| **c > 0.0).count() as f64 / n as f64;
    eprintln!(
        "{n} clean sensors; stair gyro std medians x,y,z = {stair:.1?}; tilt correlation medians = {corr:.3?}; gyro y positive in {:.0}%",
        100.0 * y_positive
    );
    assert!(stair[1] > stair[0] && stair[1] > stair[2], "{stair:?}");
    assert!(
        corr[1] > corr[0] && corr[1] > corr[2] && corr[1] > 0.15,
        "{corr:?}"
    );
    assert!(y_positive > 0.8, "{y_positive}");
}

#[test]
fn full_import_writes_every_file_with_findings() {
    let out = tempfile::tempdir().expect("temp dir");
    let dir = out.path().join("hugadb-v1");
    let report = hugadb::import_dir(
        &hugadb_dir(),
        &dir,
        "hugadb-v1",
        &ImportOptions::default(),
        &mut |_, _, _| {},
    )
    .expect("import runs");
    assert!(
        report.errors.is_empty(),
        "{:?}",
        report
            .errors
            .iter()
            .map(|e| e.to_string())
            .collect::<Vec<_>>()
    );
    let m = &report.manifest;
    assert_eq!(m.sequences.len(), 143);
    assert_eq!(m.users().len(), 15);
    assert_eq!(m.rate_hz, 30.0);
    assert!(m.fingerprint.starts_with("sha256:"));
    let expected = hugadb_counts().expect("files.tsv");
    for e in &m.sequences {
        let (_, n) = expected
            .iter()
            .find(|(f, _)| Some(f) == e.source_file.as_ref())
            .expect("entry from a listed file");
        // 58.8 -> 30 Hz: one output per 1.96 source samples, the resampler's length exactly.
        let want = gaitcast_data::signal::resampled_len(n[0], hugadb::SOURCE_RATE_HZ, 30.0);
        assert!(
            (e.samples as i64 - want as i64).abs() <= 1,
            "{}: {} of {}",
            e.id,
            e.samples,
            n[0]
        );
        assert_eq!(e.raw_label_counts.values().sum::<usize>(), n[0]);
    }
    // Participant 3's right thigh is amplified in every file; the left is clean.
    for e in m.sequences.iter().filter(|e| e.user == "p03") {
        assert!(
            e.findings.iter().any(|f| f.sensor == "right_thigh"
                && f.kind == "gyro-amplified"
                && f.action == "gyro-rescaled"),
            "{}",
            e.id
        );
        assert!(
            !e.findings.iter().any(|f| f.sensor == "left_thigh"),
            "{}",
            e.id
        );
    }
    let ds = Dataset::open(&dir).expect("dataset opens");
    ds.verify().expect("fingerprint matches the files");
    let seqs = ds.load_all().expect("sequences load");
    for (s, e) in seqs.iter().zip(&m.sequences) {
        assert!(
            s.columns.iter().flatten().all(|v| v.is_finite()),
            "{}",
            s.id
        );
        // Each class keeps 30 / 58.8 of its raw samples, up to a sample per label change.
        let (counts, _) = s.class_counts();
        for (c, code) in [(Class::LG, 1u16), (Class::SA, 3), (Class::SD, 4)] {
            let raw = e.raw_label_counts.get(&code).copied().unwrap_or(0) as f64;
            let got = counts[c.index()] as f64;
            assert!(
                (got - raw * 30.0 / hugadb::SOURCE_RATE_HZ).abs() <= 0.01 * raw + 10.0,
                "{} {c}: {got} vs raw {raw}",
                s.id
            );
        }
    }
    // Standing is kept but unscored: the first samples of 01_05 are standing.
    let s = seqs
        .iter()
        .find(|s| s.id == "p01-various-05")
        .expect("p01-various-05");
    assert_eq!(s.labels[0], Label::Excluded);
    assert_eq!(s.activity[0], 8);
}

#[test]
fn a_bad_file_is_rejected_by_line_and_the_good_ones_are_kept() {
    let src = tempfile::tempdir().expect("temp dir");
    let good = "HuGaDB_v1_various_01_04.txt";
    let bad = "HuGaDB_v1_various_01_05.txt";
    std::fs::copy(hugadb_dir().join(good), src.path().join(good)).expect("copy");
    let text = std::fs::read_to_string(hugadb_dir().join(bad)).expect("read");
    // Line 1005 (the 1001st data row) cut short with the rows after it kept: an interior
    // malformed row rejects the file (a last line cut mid-write would be dropped with a
    // finding instead, see tests/hugadb_robustness.rs in gaitcast-data).
    let cut: usize = text
        .split_inclusive('\n')
        .take(1004)
        .map(str::len)
        .sum::<usize>()
        + 17;
    let end: usize = text.split_inclusive('\n').take(1005).map(str::len).sum();
    std::fs::write(
        src.path().join(bad),
        format!("{}\n{}", &text[..cut], &text[end..]),
    )
    .expect("write");
    let out = tempfile::tempdir().expect("temp dir");
    let dir = out.path().join("partial");
    let report = hugadb::import_dir(
        src.path(),
        &dir,
        "partial",
        &ImportOptions::default(),
        &mut |_, _, _| {},
    )
    .expect("import runs");
    assert_eq!(report.errors.len(), 1);
    let msg = report.errors[0].to_string();
    assert!(msg.contains(bad) && msg.contains(":1005:"), "{msg}");
    let ds = Dataset::open(&dir).expect("the good file's dataset opens");
    assert_eq!(ds.manifest.sequences.len(), 1);
    assert_eq!(ds.manifest.rejected.len(), 1);
    assert_eq!(ds.manifest.rejected[0].file, bad);
    ds.verify().expect("what was written is intact");
    assert!(Path::new(&dir.join("sequences/p01-various-04.parquet")).is_file());
}

#[test]
fn the_defect_policies_differ_as_documented() {
    use gaitcast_data::hugadb::GyroDefectPolicy;
    let r = raw("HuGaDB_v1_various_03_00.txt");
    let accel_opts = ImportOptions {
        gyro_defect: GyroDefectPolicy::AccelOnly,
        ..ImportOptions::default()
    };
    let accel = hugadb::convert(&r, &accel_opts).expect("convert");
    let opts = ImportOptions {
        gyro_defect: GyroDefectPolicy::Rescale,
        ..ImportOptions::default()
    };
    let rescaled = hugadb::convert(&r, &opts).expect("convert");
    let f = &rescaled.entry.findings;
    assert!(
        f.iter()
            .any(|f| f.sensor == "right_thigh" && f.action == "gyro-rescaled"),
        "{f:?}"
    );
    let (a, b) = (
        accel.sequence.expect("kept"),
        rescaled.sequence.expect("kept"),
    );
    // The clean left leg is untouched; the right leg's rate is the gyro / 10, not a derivative.
    assert_eq!(a.columns[0], b.columns[0]);
    assert_ne!(a.columns[3], b.columns[3]);
    let peak = |v: &[f32]| v.iter().fold(0.0f32, |m, x| m.max(x.abs()));
    let p = peak(&b.columns[3]);
    assert!(
        (100.0..400.0).contains(&p),
        "rescaled right-thigh rate peaks at {p} deg/s"
    );
    let excl = ImportOptions {
        gyro_defect: GyroDefectPolicy::Exclude,
        ..ImportOptions::default()
    };
    let dropped = hugadb::convert(&r, &excl).expect("convert");
    assert!(dropped.sequence.is_none());
    assert_eq!(dropped.entry.findings[0].action, "file-excluded");
}
