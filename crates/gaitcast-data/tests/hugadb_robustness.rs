//! The importer's repairs and its causal chain on copies of real HuGaDB files with injected
//! defects. Needs `../shared/datasets/hugadb-v1` beside the workspace (or `GAITCAST_HUGADB`);
//! fails loudly without it, as CI always has it.

use gaitcast_data::hugadb::{
    self, ImportOptions, ImportReport, LEFT_THIGH, Processing, RIGHT_THIGH, UNREADABLE_ACTIVITY,
};
use gaitcast_data::{Dataset, Label, Sequence};
use std::path::PathBuf;

/// A file with stair ascent (2 058 raw samples) and clean thigh gyroscopes.
const FILE: &str = "HuGaDB_v1_various_01_05.txt";
/// Lines before the first data row.
const HEADER_LINES: usize = 4;

fn hugadb_dir() -> PathBuf {
    let dir = match std::env::var_os("GAITCAST_HUGADB") {
        Some(p) => PathBuf::from(p),
        // The checkout at run time, not only at compile time: a shared build cache may hold a
        // test binary built in another clone.
        None => PathBuf::from(
            std::env::var_os("CARGO_MANIFEST_DIR")
                .unwrap_or_else(|| env!("CARGO_MANIFEST_DIR").into()),
        )
        .join("../../../shared/datasets/hugadb-v1"),
    };
    assert!(
        dir.join(FILE).is_file(),
        "HuGaDB v1 is missing at {} (set GAITCAST_HUGADB): these tests need the real files",
        dir.display()
    );
    dir
}

fn real_text() -> String {
    std::fs::read_to_string(hugadb_dir().join(FILE)).expect("read the real file")
}

/// The real file with cell `column` of data row `row` (0-based) replaced by `cell`.
fn with_cells(text: &str, cells: &[(usize, usize, &str)]) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    for &(row, column, cell) in cells {
        let line = &mut lines[HEADER_LINES + row];
        let mut parts: Vec<String> = line.split('\t').map(str::to_string).collect();
        assert!(parts.len() >= 39, "row {row} has {} cells", parts.len());
        parts[column] = cell.to_string();
        *line = parts.join("\t");
    }
    lines.join("\n") + "\n"
}

fn cell(text: &str, row: usize, column: usize) -> i64 {
    text.lines()
        .nth(HEADER_LINES + row)
        .expect("row")
        .split('\t')
        .nth(column)
        .expect("cell")
        .trim()
        .parse()
        .expect("integer")
}

/// Imports `text` as FILE from a fresh folder; returns the report and the one sequence.
fn import(text: &str, opts: &ImportOptions) -> (ImportReport, Sequence, tempfile::TempDir) {
    let tmp = tempfile::tempdir().expect("temp dir");
    let src = tmp.path().join("src");
    std::fs::create_dir(&src).expect("mkdir");
    std::fs::write(src.join(FILE), text).expect("write the copy");
    let out = tmp.path().join("ds");
    let report = hugadb::import_dir(&src, &out, "ds", opts, &mut |_, _, _| {}).expect("import");
    let ds = Dataset::open(&out).expect("dataset opens");
    ds.verify().expect("fingerprint matches");
    let mut seqs = ds.load_all().expect("sequences load");
    assert_eq!(seqs.len(), 1, "the file is kept");
    (report, seqs.remove(0), tmp)
}

fn assert_clean_exit(report: &ImportReport) {
    let errors: Vec<String> = report.errors.iter().map(|e| e.to_string()).collect();
    assert!(errors.is_empty(), "{errors:?}");
    assert!(
        report.manifest.rejected.is_empty(),
        "{:?}",
        report.manifest.rejected
    );
}

#[test]
fn unused_shin_cell_out_of_range_is_ignored_and_changes_nothing() {
    let text = real_text();
    let (clean_report, clean, _a) = import(&text, &zero_phase());
    // Right shin acc x (column 6) of data row 1000, file line 1005.
    let bad = with_cells(&text, &[(1000, 6, "40000")]);
    let (report, seq, _b) = import(&bad, &zero_phase());
    assert_clean_exit(&report);
    assert_eq!(seq, clean, "the imported sequence is the clean file's");
    assert_eq!(
        report.manifest.fingerprint,
        clean_report.manifest.fingerprint
    );
    let f = &report.manifest.sequences[0].findings;
    assert_eq!(f.len(), 1, "{f:?}");
    assert_eq!(
        (
            f[0].sensor.as_str(),
            f[0].kind.as_str(),
            f[0].action.as_str()
        ),
        ("right_shin", "bad-cell", "ignored-unused-column")
    );
    for part in [FILE, "line 1005", "acc_rs_x", "40000", "outside int16"] {
        assert!(f[0].detail.contains(part), "{part} in {}", f[0].detail);
    }
    assert_eq!(f[0].samples, Some(1));
    assert!(clean_report.manifest.sequences[0].findings.is_empty());
}

#[test]
fn garbage_in_a_used_thigh_gyro_cell_is_interpolated() {
    let text = real_text();
    let gyro_y = RIGHT_THIGH + 4;
    let row = 1001;
    let bad = with_cells(&text, &[(row, gyro_y, "#%!")]);
    let (report, seq, _a) = import(&bad, &zero_phase());
    assert_clean_exit(&report);
    let f = &report.manifest.sequences[0].findings;
    assert_eq!(f.len(), 1, "{f:?}");
    assert_eq!(
        (f[0].sensor.as_str(), f[0].action.as_str(), f[0].samples),
        ("right_thigh", "interpolated", Some(1))
    );
    assert!(f[0].detail.contains("gyro_rt_y") && f[0].detail.contains("line 1006"));
    // The repair is linear interpolation between the neighbours, rounded to an LSB: the same
    // as importing the file with that value written in.
    let (prev, next) = (cell(&text, row - 1, gyro_y), cell(&text, row + 1, gyro_y));
    let mid = ((prev + next) as f64 / 2.0).round() as i64;
    let by_hand = with_cells(&text, &[(row, gyro_y, &mid.to_string())]);
    let (_, expected, _b) = import(&by_hand, &zero_phase());
    assert_eq!(seq, expected);
    let (_, clean, _c) = import(&text, &zero_phase());
    assert_eq!(seq.labels, clean.labels, "a short gap stays scored");
}

#[test]
fn a_long_gap_in_a_used_column_is_excluded_and_time_stays_continuous() {
    let text = real_text();
    let gyro_y = LEFT_THIGH + 4;
    // Raw rows 2000..=2004 (five > 3): outputs 1000, 1001, 1002 take their labels from rows
    // 2000, 2002, 2004.
    let cells: Vec<(usize, usize, &str)> = (2000..2005).map(|r| (r, gyro_y, "nan")).collect();
    let bad = with_cells(&text, &cells);
    let (report, seq, _a) = import(&bad, &zero_phase());
    assert_clean_exit(&report);
    let f = &report.manifest.sequences[0].findings;
    assert_eq!(
        (f[0].sensor.as_str(), f[0].action.as_str(), f[0].samples),
        ("left_thigh", "samples-excluded", Some(5)),
        "{f:?}"
    );
    let (_, clean, _b) = import(&text, &zero_phase());
    assert_eq!(seq.len(), clean.len(), "time stays continuous");
    for i in 0..seq.len() {
        if (1000..=1002).contains(&i) {
            assert_eq!(seq.labels[i], Label::Excluded, "output {i}");
        } else {
            assert_eq!(seq.labels[i], clean.labels[i], "output {i}");
        }
    }
    assert!(
        (1000..=1002).any(|i| clean.labels[i] != Label::Excluded),
        "the gap falls on scored samples, so the test can fail"
    );
    assert!(seq.columns.iter().flatten().all(|v| v.is_finite()));
}

#[test]
fn bad_label_excludes_its_sample() {
    let text = real_text();
    let (_, clean, _a) = import(&text, &zero_phase());
    // Row 2000 is output 1000's label source; 2001 is no output's (60 -> 30 Hz).
    let bad = with_cells(&text, &[(2000, 38, "99"), (2001, 38, "walk")]);
    let (report, seq, _b) = import(&bad, &zero_phase());
    assert_clean_exit(&report);
    assert_ne!(clean.labels[1000], Label::Excluded, "the test can fail");
    assert_eq!(seq.labels[1000], Label::Excluded);
    assert_eq!(seq.activity[1000], UNREADABLE_ACTIVITY);
    for i in (0..seq.len()).filter(|&i| i != 1000) {
        assert_eq!(seq.labels[i], clean.labels[i], "output {i}");
    }
    assert_eq!(
        seq.columns, clean.columns,
        "a label never touches the features"
    );
    let e = &report.manifest.sequences[0];
    assert_eq!(e.findings.len(), 1, "{:?}", e.findings);
    assert_eq!(
        (
            e.findings[0].sensor.as_str(),
            e.findings[0].action.as_str(),
            e.findings[0].samples
        ),
        ("labels", "samples-excluded", Some(2))
    );
    assert_eq!(e.raw_label_counts.get(&UNREADABLE_ACTIVITY), Some(&2));
    assert_eq!(
        report
            .manifest
            .activity_codes
            .get(&UNREADABLE_ACTIVITY)
            .map(String::as_str),
        Some("unreadable")
    );
}

#[test]
fn a_recording_cut_mid_write_loses_only_its_last_line() {
    let text = real_text();
    let rows = text.lines().count() - HEADER_LINES;
    // Cut 20 characters into the last row: no final newline.
    let last_start = text[..text.len() - 1].rfind('\n').expect("lines") + 1;
    let cut = &text[..last_start + 20];
    let (report, seq, _a) = import(cut, &zero_phase());
    assert_clean_exit(&report);
    let f = &report.manifest.sequences[0].findings;
    assert_eq!(
        (f[0].kind.as_str(), f[0].action.as_str()),
        ("truncated-last-line", "line-dropped"),
        "{f:?}"
    );
    assert!(
        f[0].detail
            .contains(&format!("line {}", rows + HEADER_LINES))
    );
    let e = &report.manifest.sequences[0];
    assert_eq!(e.raw_label_counts.values().sum::<usize>(), rows - 1);
    assert_eq!(seq.len(), (rows - 2) / 2 + 1);
    // The same cut row with its newline is a malformed row: the file is rejected, by line.
    let tmp = tempfile::tempdir().expect("temp dir");
    std::fs::write(tmp.path().join(FILE), format!("{cut}\n")).expect("write");
    let report = hugadb::import_dir(
        tmp.path(),
        &tmp.path().join("ds"),
        "ds",
        &zero_phase(),
        &mut |_, _, _| {},
    )
    .expect("import runs");
    assert_eq!(report.errors.len(), 1);
    let msg = report.errors[0].to_string();
    assert!(msg.contains(&format!(":{}:", rows + HEADER_LINES)), "{msg}");
}

/// The causal chain at the nominal 60 Hz, so that output i is at raw sample 2i.
fn causal() -> ImportOptions {
    ImportOptions {
        processing: Processing::Causal,
        rate_in: 60.0,
        ..ImportOptions::default()
    }
}

/// The zero-phase chain at the nominal 60 Hz.
fn zero_phase() -> ImportOptions {
    ImportOptions {
        processing: Processing::ZeroPhase,
        ..causal()
    }
}

/// Causality end to end: perturb the thigh signals of every raw sample after `t`; no causal
/// output at a time ≤ t changes, while zero-phase outputs up to 0.33 s before t do.
#[test]
fn causal_import_ignores_the_future_and_zero_phase_does_not() {
    let path = hugadb_dir().join(FILE);
    let raw = hugadb::parse_file(&path).expect("parses");
    for t in [1500usize, 3001] {
        let mut perturbed = raw.clone();
        for r in &mut perturbed.rows[t + 1..] {
            for base in [RIGHT_THIGH, LEFT_THIGH] {
                r[base] += 300;
                r[base + 2] -= 200;
                r[base + 4] += 150;
            }
        }
        for (opts, causal_chain) in [(causal(), true), (zero_phase(), false)] {
            let a = hugadb::convert(&raw, &opts).expect("convert");
            let b = hugadb::convert(&perturbed, &opts).expect("convert");
            // The perturbation must not flip the file-level gyroscope check.
            assert_eq!(a.entry.findings, b.entry.findings);
            let (a, b) = (a.sequence.expect("kept"), b.sequence.expect("kept"));
            // Output i is at raw time 2i.
            let last_past = t / 2;
            let changed_past = (0..=last_past)
                .filter(|&i| a.columns.iter().zip(&b.columns).any(|(x, y)| x[i] != y[i]))
                .count();
            let changed_after = ((t + 1).div_ceil(2)..a.len())
                .filter(|&i| a.columns.iter().zip(&b.columns).any(|(x, y)| x[i] != y[i]))
                .count();
            assert!(changed_after > 0, "the perturbation reaches later outputs");
            if causal_chain {
                assert_eq!(
                    changed_past, 0,
                    "causal outputs at or before t = {t} changed"
                );
            } else {
                assert!(
                    changed_past >= 9,
                    "zero-phase: {changed_past} outputs before t"
                );
            }
        }
    }
}

#[test]
fn processing_is_recorded_and_changes_the_data() {
    let text = real_text();
    let (zp, zs, _a) = import(&text, &zero_phase());
    let (c, cs, _b) = import(&text, &causal());
    assert_clean_exit(&c);
    let setting = |r: &ImportReport| r.manifest.source.settings.get("processing").cloned();
    assert_eq!(setting(&zp).as_deref(), Some("zero-phase"));
    assert_eq!(setting(&c).as_deref(), Some("causal"));
    assert_ne!(zp.manifest.fingerprint, c.manifest.fingerprint);
    assert_eq!(zs.labels, cs.labels, "labels do not depend on the chain");
    assert_eq!(zs.len(), cs.len());
    // The causal angle lags the zero-phase one by about the filter's 30 ms: the best-matching
    // shift of the left thigh angle, in 30 Hz samples, is 1 (33 ms).
    let (x, y) = (&zs.columns[0], &cs.columns[0]);
    let err = |k: usize| -> f64 {
        (100..x.len() - 100)
            .map(|i| (x[i] as f64 - y[i + k] as f64).powi(2))
            .sum()
    };
    let best = (0..4)
        .min_by(|&a, &b| err(a).total_cmp(&err(b)))
        .expect("shifts");
    assert_eq!(best, 1, "errors {:?}", (0..4).map(err).collect::<Vec<_>>());
}
