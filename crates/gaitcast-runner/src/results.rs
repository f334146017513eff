//! The rows a run writes, and their Parquet files. The column names and types are the
//! registry's contract (see the gaitcast-registry crate docs); the registry reads these files
//! through its views and never writes them.

use crate::error::RunnerError;
use arrow::array::{
    ArrayRef, BooleanArray, Float32Array, Float64Array, Int8Array, Int32Array, Int64Array,
    RecordBatch, StringArray,
};
use arrow::datatypes::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;
use std::path::Path;
use std::sync::Arc;

/// One metric value: per (dataset, user), offset, metric and class.
#[derive(Debug, Clone, PartialEq)]
pub struct MetricRow {
    /// The dataset the user belongs to (the experiment's, or its external test dataset).
    pub dataset: String,
    pub user: String,
    pub offset: i32,
    /// `auroc`, `auroc_repeat` (the estimate at k repeated for k + offset), `accuracy`.
    pub metric: String,
    /// `macro`, `SA`, `LG`, `SD`.
    pub class: String,
    /// `None`: no value can be computed (a macro AUROC over a scored set with one class).
    pub value: Option<f64>,
    pub n: i64,
    /// For AUROC rows: the classes averaged (a macro row over fewer than three classes says
    /// so; 1 for a per-class row; for a missing value, the classes present).
    pub n_classes: Option<i32>,
}

/// Whether a fitted model learned (see `gaitcast_models::FitCheck`): one row per model a run
/// trained (`day` 0 for cross-validation, each day for self-labelling).
#[derive(Debug, Clone, PartialEq)]
pub struct FitRow {
    pub day: i32,
    pub epochs_run: i32,
    pub best_epoch: Option<i32>,
    /// The kept epoch's training loss.
    pub train_loss: Option<f64>,
    /// The loss of the best constant predictor on the training targets.
    pub chance_loss: Option<f64>,
    pub val_loss: Option<f64>,
    pub val_auroc: Option<f64>,
    pub val_sequences: i64,
    /// Comma-separated.
    pub val_users: String,
    /// The validation rule in words.
    pub validation: String,
    pub learned: bool,
    /// Why not, `; `-separated (empty when learned).
    pub reasons: String,
}

/// One stored prediction: the probabilities of the target-window offset at step `t`.
#[derive(Debug, Clone, PartialEq)]
pub struct PredictionRow {
    pub dataset: String,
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
    pub dataset: String,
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
    /// The classes the day's macro AUROC averaged (the classes present when it has none).
    pub n_classes: Option<i32>,
}

/// Everything a run produced, before it is written.
#[derive(Debug, Clone, Default)]
pub struct RunResults {
    pub metrics: Vec<MetricRow>,
    pub predictions: Vec<PredictionRow>,
    pub confusion: Vec<ConfusionRow>,
    pub train_log: Vec<TrainLogRow>,
    pub days: Vec<DayRow>,
    pub fits: Vec<FitRow>,
}

/// A Parquet file under construction: each column's field is declared beside its values, so
/// the schema and the data cannot drift apart.
pub(crate) struct Columns {
    rows: usize,
    fields: Vec<Field>,
    arrays: Vec<ArrayRef>,
}

impl Columns {
    pub(crate) fn new(rows: usize) -> Self {
        Self {
            rows,
            fields: Vec::new(),
            arrays: Vec::new(),
        }
    }

    fn push(mut self, name: &str, ty: DataType, nullable: bool, array: ArrayRef) -> Self {
        self.fields.push(Field::new(name, ty, nullable));
        self.arrays.push(array);
        self
    }

    /// The same text in every row (the run's identity).
    pub(crate) fn constant(self, name: &str, value: &str) -> Self {
        let a = Arc::new(StringArray::from(vec![value; self.rows]));
        self.push(name, DataType::Utf8, false, a)
    }

    pub(crate) fn text<'a>(self, name: &str, values: impl Iterator<Item = &'a str>) -> Self {
        let a = Arc::new(StringArray::from(values.collect::<Vec<_>>()));
        self.push(name, DataType::Utf8, false, a)
    }

    pub(crate) fn i8(self, name: &str, values: impl Iterator<Item = i8>) -> Self {
        self.push(
            name,
            DataType::Int8,
            false,
            Arc::new(Int8Array::from_iter_values(values)),
        )
    }

    pub(crate) fn i32(self, name: &str, values: impl Iterator<Item = i32>) -> Self {
        self.push(
            name,
            DataType::Int32,
            false,
            Arc::new(Int32Array::from_iter_values(values)),
        )
    }

    pub(crate) fn i64(self, name: &str, values: impl Iterator<Item = i64>) -> Self {
        self.push(
            name,
            DataType::Int64,
            false,
            Arc::new(Int64Array::from_iter_values(values)),
        )
    }

    pub(crate) fn f32(self, name: &str, values: impl Iterator<Item = f32>) -> Self {
        self.push(
            name,
            DataType::Float32,
            false,
            Arc::new(Float32Array::from_iter_values(values)),
        )
    }

    pub(crate) fn f64(self, name: &str, values: impl Iterator<Item = f64>) -> Self {
        self.push(
            name,
            DataType::Float64,
            false,
            Arc::new(Float64Array::from_iter_values(values)),
        )
    }

    pub(crate) fn bool(self, name: &str, values: impl Iterator<Item = bool>) -> Self {
        let a = Arc::new(BooleanArray::from(values.collect::<Vec<_>>()));
        self.push(name, DataType::Boolean, false, a)
    }

    pub(crate) fn opt_i32(self, name: &str, values: impl Iterator<Item = Option<i32>>) -> Self {
        let a = Arc::new(Int32Array::from(values.collect::<Vec<_>>()));
        self.push(name, DataType::Int32, true, a)
    }

    pub(crate) fn opt_f64(self, name: &str, values: impl Iterator<Item = Option<f64>>) -> Self {
        let a = Arc::new(Float64Array::from(values.collect::<Vec<_>>()));
        self.push(name, DataType::Float64, true, a)
    }

    pub(crate) fn opt_text<'a>(
        self,
        name: &str,
        values: impl Iterator<Item = Option<&'a str>>,
    ) -> Self {
        let a = Arc::new(StringArray::from(values.collect::<Vec<_>>()));
        self.push(name, DataType::Utf8, true, a)
    }

    pub(crate) fn opt_bool(self, name: &str, values: impl Iterator<Item = Option<bool>>) -> Self {
        let a = Arc::new(BooleanArray::from(values.collect::<Vec<_>>()));
        self.push(name, DataType::Boolean, true, a)
    }

    pub(crate) fn write(self, path: &Path) -> Result<(), RunnerError> {
        let err = |e: String| RunnerError::Write {
            path: path.to_path_buf(),
            message: e,
        };
        let schema = Arc::new(Schema::new(self.fields));
        let batch =
            RecordBatch::try_new(schema.clone(), self.arrays).map_err(|e| err(e.to_string()))?;
        let file = std::fs::File::create(path).map_err(|e| err(e.to_string()))?;
        let props = WriterProperties::builder()
            .set_compression(Compression::SNAPPY)
            .build();
        let mut w =
            ArrowWriter::try_new(file, schema, Some(props)).map_err(|e| err(e.to_string()))?;
        w.write(&batch).map_err(|e| err(e.to_string()))?;
        w.close().map_err(|e| err(e.to_string()))?;
        Ok(())
    }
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
        if !self.metrics.is_empty() {
            let r = &self.metrics;
            Columns::new(r.len())
                .constant("run_id", id.run_id)
                .constant("experiment", id.experiment)
                .constant("model", id.model)
                .text("dataset", r.iter().map(|x| x.dataset.as_str()))
                .text("user", r.iter().map(|x| x.user.as_str()))
                .i32("offset", r.iter().map(|x| x.offset))
                .text("metric", r.iter().map(|x| x.metric.as_str()))
                .text("class", r.iter().map(|x| x.class.as_str()))
                .opt_f64("value", r.iter().map(|x| x.value))
                .i64("n", r.iter().map(|x| x.n))
                .opt_i32("n_classes", r.iter().map(|x| x.n_classes))
                .write(&dir.join("metrics.parquet"))?;
        }
        if !self.predictions.is_empty() {
            let r = &self.predictions;
            Columns::new(r.len())
                .constant("run_id", id.run_id)
                .text("dataset", r.iter().map(|x| x.dataset.as_str()))
                .text("user", r.iter().map(|x| x.user.as_str()))
                .text("sequence", r.iter().map(|x| x.sequence.as_str()))
                .i32("t", r.iter().map(|x| x.t))
                .i32("offset", r.iter().map(|x| x.offset))
                .f32("p_sa", r.iter().map(|x| x.p[0]))
                .f32("p_lg", r.iter().map(|x| x.p[1]))
                .f32("p_sd", r.iter().map(|x| x.p[2]))
                .i8("label", r.iter().map(|x| x.label))
                .write(&dir.join("predictions.parquet"))?;
        }
        if !self.confusion.is_empty() {
            let r = &self.confusion;
            Columns::new(r.len())
                .constant("run_id", id.run_id)
                .text("dataset", r.iter().map(|x| x.dataset.as_str()))
                .text("user", r.iter().map(|x| x.user.as_str()))
                .i32("offset", r.iter().map(|x| x.offset))
                .text("truth", r.iter().map(|x| x.truth.as_str()))
                .text("predicted", r.iter().map(|x| x.predicted.as_str()))
                .i64("count", r.iter().map(|x| x.count))
                .write(&dir.join("confusion.parquet"))?;
        }
        if !self.train_log.is_empty() {
            let r = &self.train_log;
            Columns::new(r.len())
                .constant("run_id", id.run_id)
                .i32("epoch", r.iter().map(|x| x.epoch))
                .f64("train_loss", r.iter().map(|x| x.train_loss))
                .opt_f64("val_loss", r.iter().map(|x| x.val_loss))
                .opt_f64("val_auroc", r.iter().map(|x| x.val_auroc))
                .f64("seconds", r.iter().map(|x| x.seconds))
                .write(&dir.join("train_log.parquet"))?;
        }
        if !self.days.is_empty() {
            let r = &self.days;
            Columns::new(r.len())
                .constant("run_id", id.run_id)
                .constant("experiment", id.experiment)
                .constant("model", id.model)
                .text("user", r.iter().map(|x| x.user.as_str()))
                .text("arm", r.iter().map(|x| x.arm.as_str()))
                .i32("ordering", r.iter().map(|x| x.ordering))
                .i32("day", r.iter().map(|x| x.day))
                .i32("added_sequences", r.iter().map(|x| x.added_sequences))
                .opt_f64(
                    "pseudo_label_accuracy",
                    r.iter().map(|x| x.pseudo_label_accuracy),
                )
                .opt_f64(
                    "pseudo_label_coverage",
                    r.iter().map(|x| x.pseudo_label_coverage),
                )
                .opt_f64("auroc", r.iter().map(|x| x.auroc))
                .i64("n", r.iter().map(|x| x.n))
                .opt_i32("n_classes", r.iter().map(|x| x.n_classes))
                .write(&dir.join("days.parquet"))?;
        }
        if !self.fits.is_empty() {
            let r = &self.fits;
            Columns::new(r.len())
                .constant("run_id", id.run_id)
                .constant("experiment", id.experiment)
                .constant("model", id.model)
                .i32("day", r.iter().map(|x| x.day))
                .i32("epochs_run", r.iter().map(|x| x.epochs_run))
                .opt_i32("best_epoch", r.iter().map(|x| x.best_epoch))
                .opt_f64("train_loss", r.iter().map(|x| x.train_loss))
                .opt_f64("chance_loss", r.iter().map(|x| x.chance_loss))
                .opt_f64("val_loss", r.iter().map(|x| x.val_loss))
                .opt_f64("val_auroc", r.iter().map(|x| x.val_auroc))
                .i64("val_sequences", r.iter().map(|x| x.val_sequences))
                .text("val_users", r.iter().map(|x| x.val_users.as_str()))
                .text("validation", r.iter().map(|x| x.validation.as_str()))
                .bool("learned", r.iter().map(|x| x.learned))
                .text("reasons", r.iter().map(|x| x.reasons.as_str()))
                .write(&dir.join("fits.parquet"))?;
        }
        Ok(())
    }
}
