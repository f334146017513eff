//! How a run trained: its epochs, whether each model it fitted learned, and the inner scores of
//! a recipe selection.

use gaitcast_layout::RegistryLayout;

use super::ColumnType::{Bool, F64, I32, I64, Text};
use super::{Kind, opt, req};

/// `train_log.parquet`: one row per training epoch.
pub const TRAIN_LOG: Kind = Kind {
    name: "train_log",
    dir: RegistryLayout::RUNS_DIR,
    shared: 1,
    columns: &[
        req("run_id", Text),
        req("epoch", I32),
        req("train_loss", F64),
        opt("val_loss", F64),
        opt("val_auroc", F64),
        req("seconds", F64),
    ],
};

/// `fits.parquet`: one row per model a run trained (day 0 for cross-validation): whether it
/// learned.
pub const FITS: Kind = Kind {
    name: "fits",
    dir: RegistryLayout::RUNS_DIR,
    shared: 3,
    columns: &[
        req("run_id", Text),
        req("experiment", Text),
        req("model", Text),
        req("day", I32),
        req("epochs_run", I32),
        opt("best_epoch", I32),
        opt("train_loss", F64),
        opt("chance_loss", F64),
        opt("val_loss", F64),
        opt("val_auroc", F64),
        req("val_sequences", I64),
        req("val_users", Text),
        req("validation", Text),
        req("learned", Bool),
        req("reasons", Text),
    ],
};

/// `selection.parquet`: a run that chose its recipe inside the training users (`select:`): one
/// row per candidate, inner fold and inner test user, with that user's macro AUROC at k.
pub const SELECTION: Kind = Kind {
    name: "selection",
    dir: RegistryLayout::RUNS_DIR,
    shared: 3,
    columns: &[
        req("run_id", Text),
        req("experiment", Text),
        req("model", Text),
        req("candidate", I32),
        req("recipe", Text),
        req("inner_fold", I32),
        req("user", Text),
        opt("auroc", F64),
        req("chosen", Bool),
    ],
};

row_struct! {
    /// One epoch of training. File kind [`TRAIN_LOG`], shared column `run_id`.
    pub struct TrainLogRow in TRAIN_LOG {
        pub epoch: i32,
        pub train_loss: f64,
        pub val_loss: Option<f64>,
        pub val_auroc: Option<f64>,
        pub seconds: f64,
    }
}

row_struct! {
    /// Whether a fitted model learned (see `gaitcast_models::FitCheck`): one row per model a run
    /// trained (`day` 0 for cross-validation, each day for self-labelling). File kind [`FITS`],
    /// shared columns `run_id, experiment, model`.
    pub struct FitRow in FITS {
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
}

row_struct! {
    /// One inner score of a recipe selection: candidate `candidate` (its canonical recipe in
    /// `recipe`) trained on inner fold `inner_fold`'s training users and scored on its test
    /// user `user`; `chosen` marks every row of the candidate the run trained. File kind
    /// [`SELECTION`], shared columns `run_id, experiment, model`.
    pub struct SelectionRow in SELECTION {
        pub candidate: i32,
        pub recipe: String,
        pub inner_fold: i32,
        pub user: String,
        pub auroc: Option<f64>,
        pub chosen: bool,
    }
}
