//! A suit evaluation: the steps the suit pipeline classified and the mode switches it
//! followed, each keyed by the model and the user's sequence it replayed.

use gaitcast_layout::RegistryLayout;

use super::ColumnType::{Bool, F32, F64, I64, Text};
use super::{Kind, opt, req};

/// `suit_steps.parquet` (a suit evaluation): one row per step the suit pipeline classified.
pub const SUIT_STEPS: Kind = Kind {
    name: "suit_steps",
    dir: RegistryLayout::SUIT_EVALS_DIR,
    shared: 1,
    columns: &[
        req("eval_id", Text),
        req("model_id", Text),
        req("experiment", Text),
        req("model", Text),
        req("sequence", Text),
        req("user", Text),
        req("leg", Text),
        req("t1", I64),
        req("t2", I64),
        req("t3", I64),
        req("detected_at", I64),
        req("detected_s", F64),
        req("class", Text),
        opt("truth", Text),
        opt("correct", Bool),
        req("p_sa", F32),
        req("p_lg", F32),
        req("p_sd", F32),
        // Added after the first suit evaluations: NULL in older files.
        opt("kind", Text),
        opt("transition", Text),
    ],
};

/// `suit_switches.parquet` (a suit evaluation): one row per ground-truth mode switch, with the
/// suit's latency in following it.
pub const SUIT_SWITCHES: Kind = Kind {
    name: "suit_switches",
    dir: RegistryLayout::SUIT_EVALS_DIR,
    shared: 1,
    columns: &[
        req("eval_id", Text),
        req("model_id", Text),
        req("experiment", Text),
        req("model", Text),
        req("sequence", Text),
        req("user", Text),
        req("sample", I64),
        req("time_s", F64),
        req("from", Text),
        req("to", Text),
        // Always set, but written as nullable since the first suit evaluations: kept so.
        opt("detected", Bool),
        opt("step_leg", Text),
        opt("latency_s", F64),
        opt("detection_latency_s", F64),
        // Added after the first suit evaluations: NULL in older files.
        opt("first_step_t2", I64),
        opt("lag_steps", I64),
        opt("lag_s", F64),
    ],
};

row_struct! {
    /// Which model replayed which user's sequence: the columns a suit evaluation's two kinds open
    /// with after `eval_id`.
    pub struct SuitKey {
        pub model_id: String,
        pub experiment: String,
        pub model: String,
        pub sequence: String,
        pub user: String,
    }
}

row_struct! {
    /// One step the suit pipeline classified at its T2, with the ground truth over T1..T3. File
    /// kind [`SUIT_STEPS`], shared column `eval_id`.
    pub struct SuitStepRow in SUIT_STEPS {
        pub key: SuitKey,
        pub leg: String,
        pub t1: i64,
        pub t2: i64,
        pub t3: i64,
        pub detected_at: i64,
        pub detected_s: f64,
        pub class: String,
        /// `None` when the step's samples are excluded.
        pub truth: Option<String>,
        pub correct: Option<bool>,
        pub p_sa: f32,
        pub p_lg: f32,
        pub p_sd: f32,
        /// `steady` or `transition` when scored.
        pub kind: Option<String>,
        /// A transition step's switch, `from>to`.
        pub transition: Option<String>,
    }
}

row_struct! {
    /// One ground-truth mode switch and how late the first step of the new mode was classified as
    /// such. File kind [`SUIT_SWITCHES`], shared column `eval_id`.
    pub struct SuitSwitchRow in SUIT_SWITCHES {
        pub key: SuitKey,
        pub sample: i64,
        pub time_s: f64,
        pub from: String,
        pub to: String,
        pub detected: bool,
        pub step_leg: Option<String>,
        pub latency_s: Option<f64>,
        pub detection_latency_s: Option<f64>,
        /// The T2 of the first new-mode step.
        pub first_step_t2: Option<i64>,
        /// Steps from the first new-mode step to the step that followed the switch (negative:
        /// recognised before it), and the seconds between their T2s.
        pub lag_steps: Option<i64>,
        pub lag_s: Option<f64>,
    }
}
