use super::*;
use crate::error::DataError;
use crate::schema::Label;
use std::path::Path;

fn header() -> String {
    let names: Vec<String> = (0..COLUMNS)
        .map(|c| {
            if c < 36 {
                column_name(c)
            } else if c == 38 {
                "act".into()
            } else {
                format!("EMG_{c}")
            }
        })
        .collect();
    let mut names = names;
    names[0] = "acc_rf_x".into();
    format!(
        "#Activity\twalking\n#ActivityID\t1\n#Date 10-20-15-16\n{}\n",
        names.join("\t")
    )
}

fn row(act: i32) -> String {
    let mut cells = vec!["0".to_string(); COLUMNS];
    cells[12] = "-16384".into();
    cells[30] = "-16384".into();
    cells[ACTIVITY] = act.to_string();
    cells.join("\t")
}

#[test]
fn parses_a_well_formed_file() {
    let text = format!("{}{}\n{}\n", header(), row(1), row(8));
    let raw = parse_text(Path::new("x.txt"), &text).expect("valid file");
    assert_eq!(raw.rows.len(), 2);
    assert_eq!(raw.label_counts().get(&8), Some(&1));
}

fn parse_error(text: &str) -> (usize, String) {
    match parse_text(Path::new("bad.txt"), text) {
        Err(DataError::Parse {
            line,
            message,
            path,
        }) => {
            assert_eq!(path, Path::new("bad.txt"));
            (line, message)
        }
        Err(e) => panic!("unexpected error kind {e}"),
        Ok(_) => panic!("bad input accepted"),
    }
}

fn row_with(act: i32, cells: &[(usize, &str)]) -> String {
    let mut r: Vec<String> = row(act).split('\t').map(str::to_string).collect();
    for &(c, t) in cells {
        r[c] = t.to_string();
    }
    r.join("\t")
}

fn parse_ok(text: &str) -> RawFile {
    match parse_text(Path::new("HuGaDB_v1_various_01_00.txt"), text) {
        Ok(r) => r,
        Err(e) => panic!("rejected: {e}"),
    }
}

#[test]
fn truncated_interior_row_names_the_line() {
    // A short row followed by more rows: nothing says which cells are missing.
    let short: String = row(1).chars().take(30).collect();
    let text = format!("{}{}\n{short}\n{}\n", header(), row(1), row(1));
    let (line, msg) = parse_error(&text);
    assert_eq!(line, 6);
    assert!(msg.contains("columns, expected 39"), "{msg}");
}

#[test]
fn short_last_row_with_a_newline_is_still_an_error() {
    let short: String = row(1).chars().take(30).collect();
    let text = format!("{}{}\n{short}\n", header(), row(1));
    let (line, msg) = parse_error(&text);
    assert_eq!(line, 6);
    assert!(msg.contains("columns, expected 39"), "{msg}");
}

#[test]
fn last_row_cut_mid_write_is_dropped() {
    let mut text = format!("{}{}\n{}\n{}\n", header(), row(1), row(3), row(1));
    text.truncate(text.len() - 20);
    let raw = parse_ok(&text);
    assert_eq!(raw.rows.len(), 2);
    assert_eq!(raw.rows[1][ACTIVITY], 3);
    let d = raw
        .dropped_last_line
        .as_ref()
        .expect("dropped line reported");
    assert_eq!(d.line, 7);
    assert!(d.cells < COLUMNS, "{d:?}");
    let f = repair(&raw, &ImportOptions::default()).findings;
    assert_eq!(f.len(), 1, "{f:?}");
    assert_eq!(
        (f[0].kind.as_str(), f[0].action.as_str()),
        ("truncated-last-line", "line-dropped")
    );
    assert!(f[0].detail.contains("line 7"), "{}", f[0].detail);
    // A file whose only data row is cut has no samples left: rejected.
    let mut only = format!("{}{}\n", header(), row(1));
    only.truncate(only.len() - 20);
    let (_, msg) = parse_error(&only);
    assert!(msg.contains("no samples"), "{msg}");
}

#[test]
fn wrong_column_count_names_the_line() {
    let text = format!("{}{}\n{}\t5\n", header(), row(1), row(1));
    let (line, msg) = parse_error(&text);
    assert_eq!(line, 6);
    assert!(msg.contains("40 columns"), "{msg}");
    // Too many cells on an unterminated last line is not a cut: still an error.
    let text = format!("{}{}\n{}\t5", header(), row(1), row(1));
    let (line, _) = parse_error(&text);
    assert_eq!(line, 6);
}

#[test]
fn non_integer_cell_is_listed_not_fatal() {
    let text = format!(
        "{}{}\n{}\n",
        header(),
        row(1),
        row_with(1, &[(RIGHT_THIGH, "12.5")])
    );
    let raw = parse_ok(&text);
    assert_eq!(raw.rows.len(), 2);
    assert_eq!(
        raw.bad_cells,
        vec![BadCell {
            row: 1,
            line: 6,
            column: RIGHT_THIGH,
            text: "12.5".into(),
            defect: CellDefect::NotInteger,
        }]
    );
    assert_eq!(raw.rows[1][RIGHT_THIGH], 0, "placeholder");
    assert_eq!(raw.lines, vec![5, 6]);
}

#[test]
fn out_of_range_sensor_cell_is_listed_and_emg_is_not_range_checked() {
    // Shin acc x of the right leg (column 6) past int16; EMG is uint8 upstream and unused,
    // its values are not checked.
    let text = format!(
        "{}{}\n",
        header(),
        row_with(1, &[(6, "40000"), (36, "40000")])
    );
    let raw = parse_ok(&text);
    assert_eq!(raw.bad_cells.len(), 1, "{:?}", raw.bad_cells);
    assert_eq!(raw.bad_cells[0].column, 6);
    assert_eq!(raw.bad_cells[0].defect, CellDefect::OutOfRange);
    assert_eq!(raw.rows[0][36], 40000);
    // The int16 limits themselves are valid readings (a clipped gyroscope).
    let text = format!(
        "{}{}\n",
        header(),
        row_with(1, &[(15, "32767"), (16, "-32768")])
    );
    assert!(parse_ok(&text).bad_cells.is_empty());
}

#[test]
fn unknown_or_unreadable_label_becomes_the_unreadable_code() {
    let text = format!(
        "{}{}\n{}\n{}\n",
        header(),
        row(1),
        row(42),
        row_with(1, &[(ACTIVITY, "x")])
    );
    let raw = parse_ok(&text);
    let defects: Vec<(usize, CellDefect)> =
        raw.bad_cells.iter().map(|b| (b.line, b.defect)).collect();
    assert_eq!(
        defects,
        vec![
            (6, CellDefect::UnknownActivity),
            (7, CellDefect::NotInteger)
        ]
    );
    assert_eq!(raw.rows[1][ACTIVITY], UNREADABLE_ACTIVITY as i32);
    assert_eq!(raw.label_counts().get(&UNREADABLE_ACTIVITY), Some(&2));
}

#[test]
fn used_columns_are_the_thigh_tilt_and_gyro_axes_and_the_label() {
    let used: Vec<String> = (0..COLUMNS)
        .filter(|&c| column_used(c))
        .map(column_name)
        .collect();
    assert_eq!(
        used,
        [
            "acc_rt_x",
            "acc_rt_z",
            "gyro_rt_x",
            "gyro_rt_y",
            "gyro_rt_z",
            "acc_lt_x",
            "acc_lt_z",
            "gyro_lt_x",
            "gyro_lt_y",
            "gyro_lt_z",
            "act"
        ]
    );
}

/// A file of `n` rows whose right-thigh gyro y ramps 10, 20, 30, …, with `bad` rows of that
/// column unreadable.
fn ramp_file(n: usize, bad: &[usize]) -> RawFile {
    let g = RIGHT_THIGH + 4;
    let mut text = header();
    for i in 0..n {
        let v = if bad.contains(&i) {
            "garbage".to_string()
        } else {
            (10 * (i + 1)).to_string()
        };
        text.push_str(&row_with(1, &[(g, &v)]));
        text.push('\n');
    }
    parse_ok(&text)
}

#[test]
fn short_gap_is_interpolated_zero_phase_and_held_causally() {
    let g = RIGHT_THIGH + 4;
    let raw = ramp_file(10, &[3, 4, 5]);
    let zp = repair(
        &raw,
        &ImportOptions {
            processing: Processing::ZeroPhase,
            ..ImportOptions::default()
        },
    );
    let vals: Vec<i32> = zp.raw.rows.iter().map(|r| r[g]).collect();
    assert_eq!(vals, [10, 20, 30, 40, 50, 60, 70, 80, 90, 100]);
    assert!(zp.excluded.iter().all(|e| !e));
    assert_eq!(zp.findings.len(), 1);
    let f = &zp.findings[0];
    assert_eq!(
        (f.sensor.as_str(), f.kind.as_str(), f.action.as_str()),
        ("right_thigh", "bad-cell", "interpolated")
    );
    assert_eq!(f.samples, Some(3));
    assert!(
        f.detail.contains("lines 8-10") && f.detail.contains("gyro_rt_y"),
        "{}",
        f.detail
    );
    let causal = repair(
        &raw,
        &ImportOptions {
            processing: Processing::Causal,
            ..ImportOptions::default()
        },
    );
    let vals: Vec<i32> = causal.raw.rows.iter().map(|r| r[g]).collect();
    assert_eq!(vals, [10, 20, 30, 30, 30, 30, 70, 80, 90, 100]);
    assert_eq!(causal.findings[0].action, "held-last-value");
    assert!(causal.excluded.iter().all(|e| !e));
}

#[test]
fn long_gap_is_filled_and_excluded() {
    let raw = ramp_file(12, &[2, 3, 4, 5]);
    let zero_phase = ImportOptions {
        processing: Processing::ZeroPhase,
        ..ImportOptions::default()
    };
    let r = repair(&raw, &zero_phase);
    let excluded: Vec<usize> = (0..12).filter(|&i| r.excluded[i]).collect();
    assert_eq!(excluded, [2, 3, 4, 5]);
    assert_eq!(r.findings[0].action, "samples-excluded");
    assert_eq!(r.findings[0].samples, Some(4));
    // Filled all the same, so the filters see no step.
    assert_eq!(r.raw.rows[4][RIGHT_THIGH + 4], 50);
    // A longer allowance keeps them.
    let lenient = repair(
        &raw,
        &ImportOptions {
            max_repair_gap: 4,
            ..zero_phase
        },
    );
    assert!(lenient.excluded.iter().all(|e| !e));
}

#[test]
fn gap_at_the_start_holds_the_first_valid_value_and_is_excluded_causally() {
    let g = RIGHT_THIGH + 4;
    let raw = ramp_file(6, &[0]);
    let zp = repair(
        &raw,
        &ImportOptions {
            processing: Processing::ZeroPhase,
            ..ImportOptions::default()
        },
    );
    assert_eq!(zp.raw.rows[0][g], 20);
    assert!(!zp.excluded[0]);
    let causal = repair(
        &raw,
        &ImportOptions {
            processing: Processing::Causal,
            ..ImportOptions::default()
        },
    );
    assert!(causal.excluded[0] && !causal.excluded[1]);
    assert_eq!(causal.findings[0].action, "samples-excluded");
}

#[test]
fn bad_label_excludes_its_sample_and_unused_column_is_ignored() {
    let text = format!(
        "{}{}\n{}\n{}\n{}\n",
        header(),
        row(1),
        row_with(1, &[(ACTIVITY, "?")]),
        row_with(1, &[(24, "99999")]),
        row(1)
    );
    let raw = parse_ok(&text);
    let r = repair(&raw, &ImportOptions::default());
    assert_eq!(r.excluded, [false, true, false, false]);
    let got: Vec<(&str, &str)> = r
        .findings
        .iter()
        .map(|f| (f.sensor.as_str(), f.action.as_str()))
        .collect();
    // Sorted by column: left shin acc x (24) before act (38).
    assert_eq!(
        got,
        [
            ("left_shin", "ignored-unused-column"),
            ("labels", "samples-excluded")
        ]
    );
    assert!(
        r.findings[0].detail.contains("line 7")
            && r.findings[0].detail.contains("acc_ls_x")
            && r.findings[0].detail.contains("99999"),
        "{}",
        r.findings[0].detail
    );
    // The unused cell keeps its placeholder: nothing reads it.
    assert_eq!(r.raw.rows[2][24], 0);
}

#[test]
fn bad_label_sample_is_excluded_in_the_sequence() {
    // Eight rows of walking, the label of row 4 unreadable: at 30 Hz, output 2 takes row 4.
    let mut text = header();
    for i in 0..8 {
        let r = if i == 4 {
            row_with(1, &[(ACTIVITY, "1x")])
        } else {
            row(1)
        };
        text.push_str(&r);
        text.push('\n');
    }
    let raw = parse_ok(&text);
    let c = convert(&raw, &ImportOptions::default()).expect("converts");
    let seq = c.sequence.expect("kept");
    assert_eq!(
        seq.labels,
        [
            Label::Class(Class::LG),
            Label::Class(Class::LG),
            Label::Excluded,
            Label::Class(Class::LG)
        ]
    );
    assert_eq!(seq.activity[2], UNREADABLE_ACTIVITY);
    assert_eq!(c.entry.raw_label_counts.get(&UNREADABLE_ACTIVITY), Some(&1));
}

#[test]
fn missing_header_and_empty_body_are_errors() {
    let (line, msg) = parse_error(&row(1));
    assert_eq!(line, 1);
    assert!(msg.contains("#Activity"), "{msg}");
    let (_, msg) = parse_error(&header());
    assert!(msg.contains("no samples"), "{msg}");
}

#[test]
fn file_names_give_user_and_sequence() {
    let (u, id, cond) =
        names_from_file(Path::new("/x/HuGaDB_v1_various_03_18.txt")).expect("valid name");
    assert_eq!(
        (u.as_str(), id.as_str(), cond.as_str()),
        ("p03", "p03-various-18", "various")
    );
    assert!(names_from_file(Path::new("notes.txt")).is_err());
}
