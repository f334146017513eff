//! The rows a run writes, and their Parquet files. The column names and types are the
//! registry's contract (see the gaitcast-registry crate docs); the registry reads these files
//! through its views and never writes them.

use crate::error::RunnerError;
use arrow::array::{
    ArrayRef, Float32Array, Float64Array, Int8Array, Int32Array, Int64Array, RecordBatch,
    StringArray,
};
use arrow::datatypes::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;
use std::path::Path;
use std::sync::Arc;

/// One metric value: per user, offset, metric and class.
#[derive(Debug, Clone, PartialEq)]
pub struct MetricRow {
    pub user: String,
    pub offset: i32,
    /// `auroc`, `auroc_repeat` (the estimate at k repeated for k + offset), `accuracy`.
    pub metric: String,
    /// `macro`, `SA`, `LG`, `SD`.
    pub class: String,
    pub value: f64,
    pub n: i64,
}

/// One stored prediction: the probabilities of the target-window offset at step `t`.
#[derive(Debug, Clone, PartialEq)]
pub struct PredictionRow {
    pub user: String,
    pub sequence: String,
    pub t: i32,
    pub offset: i32,
    pub p: [f32; 3],
    /// The label at `t + offset` (class index, −1 when there is none).
    pub label: i8,
}

/// One cell of a confusion matrix.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfusionRow {
    pub user: String,
    pub offset: i32,
    pub truth: String,
    pub predicted: String,
    pub count: i64,
}

/// One epoch of training.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainLogRow {
    pub epoch: i32,
    pub train_loss: f64,
    pub val_loss: Option<f64>,
    pub val_auroc: Option<f64>,
    pub seconds: f64,
}

/// One day of a self-labelling run.
#[derive(Debug, Clone, PartialEq)]
pub struct DayRow {
    pub user: String,
    pub arm: String,
    pub ordering: i32,
    pub day: i32,
    /// New-user sequences in the training set that day.
    pub added_sequences: i32,
    /// Agreement of the labels added that day with the ground truth (None on day 0).
    pub pseudo_label_accuracy: Option<f64>,
    /// Fraction of the added samples that received a label.
    pub pseudo_label_coverage: Option<f64>,
    pub auroc: Option<f64>,
    pub n: i64,
}

/// Everything a run produced, before it is written.
#[derive(Debug, Clone, Default)]
pub struct RunResults {
    pub metrics: Vec<MetricRow>,
    pub predictions: Vec<PredictionRow>,
    pub confusion: Vec<ConfusionRow>,
    pub train_log: Vec<TrainLogRow>,
    pub days: Vec<DayRow>,
}

fn write_batch(path: &Path, fields: Vec<Field>, cols: Vec<ArrayRef>) -> Result<(), RunnerError> {
    let schema = Arc::new(Schema::new(fields));
    let err = |e: String| RunnerError::Write {
        path: path.to_path_buf(),
        message: e,
    };
    let batch = RecordBatch::try_new(schema.clone(), cols).map_err(|e| err(e.to_string()))?;
    let file = std::fs::File::create(path).map_err(|e| err(e.to_string()))?;
    let props = WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .build();
    let mut w = ArrowWriter::try_new(file, schema, Some(props)).map_err(|e| err(e.to_string()))?;
    w.write(&batch).map_err(|e| err(e.to_string()))?;
    w.close().map_err(|e| err(e.to_string()))?;
    Ok(())
}

fn text(n: usize, v: &str) -> ArrayRef {
    Arc::new(StringArray::from(vec![v; n]))
}

fn texts<T>(rows: &[T], f: impl Fn(&T) -> &str) -> ArrayRef {
    Arc::new(StringArray::from(rows.iter().map(f).collect::<Vec<_>>()))
}

/// Identity columns every file repeats.
pub struct RunIdentity<'a> {
    pub run_id: &'a str,
    pub experiment: &'a str,
    pub model: &'a str,
}

impl RunResults {
    /// Writes the non-empty kinds into `dir` (`metrics.parquet`, …).
    pub fn write(&self, dir: &Path, id: &RunIdentity<'_>) -> Result<(), RunnerError> {
        let s = |n: &str| Field::new(n, DataType::Utf8, false);
        if !self.metrics.is_empty() {
            let r = &self.metrics;
            let n = r.len();
            write_batch(
                &dir.join("metrics.parquet"),
                vec![
                    s("run_id"),
                    s("experiment"),
                    s("model"),
                    s("user"),
                    Field::new("offset", DataType::Int32, false),
                    s("metric"),
                    s("class"),
                    Field::new("value", DataType::Float64, false),
                    Field::new("n", DataType::Int64, false),
                ],
                vec![
                    text(n, id.run_id),
                    text(n, id.experiment),
                    text(n, id.model),
                    texts(r, |x| &x.user),
                    Arc::new(Int32Array::from_iter_values(r.iter().map(|x| x.offset))),
                    texts(r, |x| &x.metric),
                    texts(r, |x| &x.class),
                    Arc::new(Float64Array::from_iter_values(r.iter().map(|x| x.value))),
                    Arc::new(Int64Array::from_iter_values(r.iter().map(|x| x.n))),
                ],
            )?;
        }
        if !self.predictions.is_empty() {
            let r = &self.predictions;
            let n = r.len();
            let p = |k: usize| -> ArrayRef {
                Arc::new(Float32Array::from_iter_values(r.iter().map(|x| x.p[k])))
            };
            write_batch(
                &dir.join("predictions.parquet"),
                vec![
                    s("run_id"),
                    s("user"),
                    s("sequence"),
                    Field::new("t", DataType::Int32, false),
                    Field::new("offset", DataType::Int32, false),
                    Field::new("p_sa", DataType::Float32, false),
                    Field::new("p_lg", DataType::Float32, false),
                    Field::new("p_sd", DataType::Float32, false),
                    Field::new("label", DataType::Int8, false),
                ],
                vec![
                    text(n, id.run_id),
                    texts(r, |x| &x.user),
                    texts(r, |x| &x.sequence),
                    Arc::new(Int32Array::from_iter_values(r.iter().map(|x| x.t))),
                    Arc::new(Int32Array::from_iter_values(r.iter().map(|x| x.offset))),
                    p(0),
                    p(1),
                    p(2),
                    Arc::new(Int8Array::from_iter_values(r.iter().map(|x| x.label))),
                ],
            )?;
        }
        if !self.confusion.is_empty() {
            let r = &self.confusion;
            let n = r.len();
            write_batch(
                &dir.join("confusion.parquet"),
                vec![
                    s("run_id"),
                    s("user"),
                    Field::new("offset", DataType::Int32, false),
                    s("truth"),
                    s("predicted"),
                    Field::new("count", DataType::Int64, false),
                ],
                vec![
                    text(n, id.run_id),
                    texts(r, |x| &x.user),
                    Arc::new(Int32Array::from_iter_values(r.iter().map(|x| x.offset))),
                    texts(r, |x| &x.truth),
                    texts(r, |x| &x.predicted),
                    Arc::new(Int64Array::from_iter_values(r.iter().map(|x| x.count))),
                ],
            )?;
        }
        if !self.train_log.is_empty() {
            let r = &self.train_log;
            let n = r.len();
            write_batch(
                &dir.join("train_log.parquet"),
                vec![
                    s("run_id"),
                    Field::new("epoch", DataType::Int32, false),
                    Field::new("train_loss", DataType::Float64, false),
                    Field::new("val_loss", DataType::Float64, true),
                    Field::new("val_auroc", DataType::Float64, true),
                    Field::new("seconds", DataType::Float64, false),
                ],
                vec![
                    text(n, id.run_id),
                    Arc::new(Int32Array::from_iter_values(r.iter().map(|x| x.epoch))),
                    Arc::new(Float64Array::from_iter_values(
                        r.iter().map(|x| x.train_loss),
                    )),
                    Arc::new(Float64Array::from(
                        r.iter().map(|x| x.val_loss).collect::<Vec<_>>(),
                    )),
                    Arc::new(Float64Array::from(
                        r.iter().map(|x| x.val_auroc).collect::<Vec<_>>(),
                    )),
                    Arc::new(Float64Array::from_iter_values(r.iter().map(|x| x.seconds))),
                ],
            )?;
        }
        if !self.days.is_empty() {
            let r = &self.days;
            let n = r.len();
            write_batch(
                &dir.join("days.parquet"),
                vec![
                    s("run_id"),
                    s("experiment"),
                    s("model"),
                    s("user"),
                    s("arm"),
                    Field::new("ordering", DataType::Int32, false),
                    Field::new("day", DataType::Int32, false),
                    Field::new("added_sequences", DataType::Int32, false),
                    Field::new("pseudo_label_accuracy", DataType::Float64, true),
                    Field::new("pseudo_label_coverage", DataType::Float64, true),
                    Field::new("auroc", DataType::Float64, true),
                    Field::new("n", DataType::Int64, false),
                ],
                vec![
                    text(n, id.run_id),
                    text(n, id.experiment),
                    text(n, id.model),
                    texts(r, |x| &x.user),
                    texts(r, |x| &x.arm),
                    Arc::new(Int32Array::from_iter_values(r.iter().map(|x| x.ordering))),
                    Arc::new(Int32Array::from_iter_values(r.iter().map(|x| x.day))),
                    Arc::new(Int32Array::from_iter_values(
                        r.iter().map(|x| x.added_sequences),
                    )),
                    Arc::new(Float64Array::from(
                        r.iter()
                            .map(|x| x.pseudo_label_accuracy)
                            .collect::<Vec<_>>(),
                    )),
                    Arc::new(Float64Array::from(
                        r.iter()
                            .map(|x| x.pseudo_label_coverage)
                            .collect::<Vec<_>>(),
                    )),
                    Arc::new(Float64Array::from(
                        r.iter().map(|x| x.auroc).collect::<Vec<_>>(),
                    )),
                    Arc::new(Int64Array::from_iter_values(r.iter().map(|x| x.n))),
                ],
            )?;
        }
        Ok(())
    }
}
