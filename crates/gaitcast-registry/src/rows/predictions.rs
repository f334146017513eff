//! The stored predictions: the probabilities of each target-window offset, step by step.

use gaitcast_layout::RegistryLayout;

use super::ColumnType::{F32, I8, I32, Text};
use super::{Kind, req};

/// `predictions.parquet`: the stored probabilities per step and offset.
pub const PREDICTIONS: Kind = Kind {
    name: "predictions",
    dir: RegistryLayout::RUNS_DIR,
    shared: 1,
    columns: &[
        req("run_id", Text),
        req("dataset", Text),
        req("user", Text),
        req("sequence", Text),
        req("t", I32),
        req("offset", I32),
        req("p_sa", F32),
        req("p_lg", F32),
        req("p_sd", F32),
        req("label", I8),
    ],
};

row_struct! {
    /// One stored prediction: the probabilities of the target-window offset at step `t`. File kind
    /// [`PREDICTIONS`], shared column `run_id`.
    pub struct PredictionRow in PREDICTIONS {
        pub dataset: String,
        pub user: String,
        pub sequence: String,
        pub t: i32,
        pub offset: i32,
        /// SA, LG, SD (columns `p_sa, p_lg, p_sd`).
        pub p: [f32; 3],
        /// The label at `t + offset` (class index, −1 when there is none).
        pub label: i8,
    }
}
