//! Self-labelling: one row per day of a run, and the labels each day added against the truth.

use gaitcast_layout::RegistryLayout;

use super::ColumnType::{F64, I32, I64, Text};
use super::{Kind, opt, req};

/// `days.parquet`: one row per day of a self-labelling run: what the day trained on and how it
/// scored.
pub const DAYS: Kind = Kind {
    name: "days",
    dir: RegistryLayout::RUNS_DIR,
    shared: 3,
    columns: &[
        req("run_id", Text),
        req("experiment", Text),
        req("model", Text),
        req("user", Text),
        req("arm", Text),
        req("ordering", I32),
        req("day", I32),
        req("added_sequences", I32),
        opt("pseudo_label_accuracy", F64),
        opt("pseudo_label_coverage", F64),
        opt("auroc", F64),
        req("n", I64),
        opt("n_classes", I32),
        opt("delta", I32),
        opt("pseudo_label_without_truth", F64),
        opt("sequences", Text),
    ],
};

/// `pseudo_labels.parquet`: per day of a self-labelling run, the labels it added against the
/// truth, one row per (truth, label) cell.
pub const PSEUDO_LABELS: Kind = Kind {
    name: "pseudo_labels",
    dir: RegistryLayout::RUNS_DIR,
    shared: 3,
    columns: &[
        req("run_id", Text),
        req("experiment", Text),
        req("model", Text),
        req("user", Text),
        req("arm", Text),
        req("ordering", I32),
        req("day", I32),
        req("truth", Text),
        req("label", Text),
        req("count", I64),
    ],
};

row_struct! {
    /// One day of a self-labelling run. File kind [`DAYS`], shared columns `run_id, experiment,
    /// model`.
    pub struct DayRow in DAYS {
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
        /// The δ the arm labelled at (None for the ground-truth arm).
        pub delta: Option<i32>,
        /// Of the samples labelled for that day, the share without a walking label in the truth
        /// (standing, turning, …), which the ground-truth arm never trains on.
        pub pseudo_label_without_truth: Option<f64>,
        /// The day's test sequences, comma-separated.
        pub sequences: Option<String>,
    }
}

row_struct! {
    /// One cell of a day's added labels against the truth: `truth` and `label` are `SA`, `LG`,
    /// `SD`, or `none` (no walking label; no label given). File kind [`PSEUDO_LABELS`], shared
    /// columns `run_id, experiment, model`.
    pub struct PseudoLabelRow in PSEUDO_LABELS {
        pub user: String,
        pub arm: String,
        pub ordering: i32,
        pub day: i32,
        pub truth: String,
        pub label: String,
        pub count: i64,
    }
}
