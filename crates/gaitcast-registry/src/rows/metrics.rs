//! Scores: the metrics a run computed per user and offset, and the cells of its confusion
//! matrices.

use gaitcast_layout::RegistryLayout;

use super::ColumnType::{F64, I32, I64, Text};
use super::{Kind, opt, req};

/// `metrics.parquet`: one metric value per (dataset, user), offset, metric and class.
pub const METRICS: Kind = Kind {
    name: "metrics",
    dir: RegistryLayout::RUNS_DIR,
    shared: 3,
    columns: &[
        req("run_id", Text),
        req("experiment", Text),
        req("model", Text),
        req("dataset", Text),
        req("user", Text),
        req("offset", I32),
        req("metric", Text),
        req("class", Text),
        opt("value", F64),
        req("n", I64),
        opt("n_classes", I32),
    ],
};

/// `confusion.parquet`: the cells of the confusion matrices.
pub const CONFUSION: Kind = Kind {
    name: "confusion",
    dir: RegistryLayout::RUNS_DIR,
    shared: 1,
    columns: &[
        req("run_id", Text),
        req("dataset", Text),
        req("user", Text),
        req("offset", I32),
        req("truth", Text),
        req("predicted", Text),
        req("count", I64),
    ],
};

row_struct! {
    /// One metric value: per (dataset, user), offset, metric and class. File kind [`METRICS`],
    /// shared columns `run_id, experiment, model`.
    pub struct MetricRow in METRICS {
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
}

row_struct! {
    /// One cell of a confusion matrix. File kind [`CONFUSION`], shared column `run_id`.
    pub struct ConfusionRow in CONFUSION {
        pub dataset: String,
        pub user: String,
        pub offset: i32,
        pub truth: String,
        pub predicted: String,
        pub count: i64,
    }
}
