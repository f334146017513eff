//! The contract against itself: the kinds' shapes, the writer's refusals, files of older or
//! other shapes read back.

use gaitcast_layout::RegistryLayout;

use super::ColumnType::{I64, Text};
use super::*;

#[test]
fn shared_columns_are_required_text_in_the_writers_order() {
    let mut names: Vec<&str> = KINDS.iter().map(|kind| kind.name).collect();
    names.sort_unstable();
    names.dedup();
    assert_eq!(names.len(), KINDS.len(), "kind names are unique");
    for kind in KINDS {
        let shared = &kind.columns[..kind.shared];
        assert!(
            shared.iter().all(|c| c.ty == Text && !c.nullable),
            "{}",
            kind.name
        );
        let names: Vec<&str> = shared.iter().map(|c| c.name).collect();
        let expected: &[&str] = if kind.dir == RegistryLayout::RUNS_DIR {
            &["run_id", "experiment", "model"][..kind.shared]
        } else {
            &["eval_id"]
        };
        assert_eq!(names, expected, "{}", kind.name);
        let mut columns = kind.column_names();
        columns.sort_unstable();
        columns.dedup();
        assert_eq!(columns.len(), kind.columns.len(), "{}", kind.name);
    }
}

/// A train-log row that writes what it is told, to probe the writer's checks.
#[derive(Debug, Clone, PartialEq)]
struct Probe(Vec<Cell<'static>>);

impl Cells for Probe {
    fn put(&self, out: &mut RowWriter) {
        for cell in &self.0 {
            out.put(*cell);
        }
    }
    fn get(_: &mut RowReader<'_>) -> Option<Self> {
        None
    }
}

impl Row for Probe {
    const KIND: &'static Kind = &TRAIN_LOG;
}

fn probe_error(cells: Vec<Cell<'static>>) -> String {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("train_log.parquet");
    let error = write_file(&path, &["r"], &[Probe(cells)]).expect_err("refused");
    assert!(!path.exists(), "nothing is written for a refused row");
    error.to_string()
}

#[test]
fn the_writer_refuses_rows_that_break_the_contract() {
    let good = vec![
        Cell::Int(Some(0)),
        Cell::Float(Some(1.0)),
        Cell::Float(None),
        Cell::Float(None),
        Cell::Float(Some(2.0)),
    ];
    let dir = tempfile::tempdir().expect("tempdir");
    write_file(
        &dir.path().join("train_log.parquet"),
        &["r"],
        &[Probe(good.clone())],
    )
    .expect("a row that fits is written");

    let mut null_required = good.clone();
    null_required[1] = Cell::Float(None);
    assert!(probe_error(null_required).contains("train_loss may not be NULL"));

    let mut wrong_type = good.clone();
    wrong_type[0] = Cell::Text(Some("zero"));
    assert!(probe_error(wrong_type).contains("column epoch"));

    let mut overflow = good.clone();
    overflow[0] = Cell::Int(Some(i64::MAX));
    assert!(probe_error(overflow).contains("column epoch"));

    let short = good[..4].to_vec();
    assert!(probe_error(short).contains("5 cells for the 6 columns"));

    let mut long = good.clone();
    long.push(Cell::Int(Some(1)));
    assert!(probe_error(long).contains("more cells"));

    let error = write_file(&dir.path().join("x.parquet"), &[], &[Probe(good)])
        .expect_err("the run id is missing");
    assert!(error.to_string().contains("1 shared columns"), "{error}");
}

/// `metrics` as it was before `n_classes`.
const OLD_METRICS: Kind = Kind {
    name: "metrics",
    dir: RegistryLayout::RUNS_DIR,
    shared: 3,
    columns: METRICS.columns.split_at(METRICS.columns.len() - 1).0,
};

#[derive(Debug)]
struct OldMetric(MetricRow);

impl Cells for OldMetric {
    fn put(&self, out: &mut RowWriter) {
        let row = &self.0;
        out.put(&row.dataset);
        out.put(&row.user);
        out.put(row.offset);
        out.put(&row.metric);
        out.put(&row.class);
        out.put(row.value);
        out.put(row.n);
    }
    fn get(_: &mut RowReader<'_>) -> Option<Self> {
        None
    }
}

impl Row for OldMetric {
    const KIND: &'static Kind = &OLD_METRICS;
}

#[test]
fn a_file_written_before_a_column_existed_reads_it_as_null() {
    let row = MetricRow {
        dataset: "d".into(),
        user: "u".into(),
        offset: 1,
        metric: "auroc".into(),
        class: "macro".into(),
        value: Some(0.5),
        n: 3,
        n_classes: Some(3),
    };
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("metrics.parquet");
    write_file(&path, &["r", "e", "m"], &[OldMetric(row.clone())]).expect("write");
    let back = read_file::<MetricRow>(&path).expect("read");
    assert_eq!(
        back,
        vec![(
            vec!["r".to_owned(), "e".to_owned(), "m".to_owned()],
            MetricRow {
                n_classes: None,
                ..row
            }
        )]
    );
}

/// `confusion` with a 64-bit `offset`: a file the contract does not describe.
const WIDE_OFFSET: Kind = Kind {
    name: "confusion",
    dir: RegistryLayout::RUNS_DIR,
    shared: 1,
    columns: &[req("run_id", Text), req("offset", I64)],
};

struct WideOffset;

impl Cells for WideOffset {
    fn put(&self, out: &mut RowWriter) {
        out.put(5_i64);
    }
    fn get(_: &mut RowReader<'_>) -> Option<Self> {
        None
    }
}

impl Row for WideOffset {
    const KIND: &'static Kind = &WIDE_OFFSET;
}

#[test]
fn a_file_of_another_shape_is_an_error_on_reading() {
    let dir = tempfile::tempdir().expect("tempdir");
    let wide = dir.path().join("wide.parquet");
    write_file(&wide, &["r"], &[WideOffset]).expect("write");
    let error = read_file::<ConfusionRow>(&wide).expect_err("offset is not INTEGER");
    assert!(
        error
            .to_string()
            .contains("column offset is Int64, the contract says Int32"),
        "{error}"
    );

    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("confusion.parquet");
    // A train log read as a confusion matrix: `run_id` fits, `offset` is missing (NULL in a
    // required column), so the rows do not read.
    let log = TrainLogRow {
        epoch: 0,
        train_loss: 1.0,
        val_loss: None,
        val_auroc: None,
        seconds: 1.0,
    };
    write_file(&path, &["r"], &[log]).expect("write");
    let error = read_file::<ConfusionRow>(&path).expect_err("not a confusion file");
    assert!(
        error.to_string().contains("does not read as a confusion"),
        "{error}"
    );
    let error = read_file::<MetricRow>(&path).expect_err("not a metrics file");
    assert!(error.to_string().contains("shared column"), "{error}");
}
