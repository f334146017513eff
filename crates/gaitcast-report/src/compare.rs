//! The plain data of the comparison pages: runs or experiments side by side
//! ([`CompareData`]), and the variants of one experiment's sweep ([`SweepData`]).
//!
//! As with [`crate::ExperimentData`], the caller fills these from the registry; the renderer
//! computes every mean, interval and test from the per-user values given here, one value per
//! user (each user's seeds averaged first).

use serde::{Deserialize, Serialize};

use crate::input::{CurvePoint, UserScore};

/// Items compared side by side: experiments, models of experiments, sweep variants or single
/// runs. Each item is one column of the per-user table and one curve of the offset plot.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CompareData {
    /// The page title (e.g. `tiny vs tiny-b`).
    pub title: String,
    /// The items in the order given: the order of the columns, colours and pairs.
    pub items: Vec<CompareItem>,
    /// Per-user AUROC at offset 0: `model` is the item's [`CompareItem::label`]; one value per
    /// item, user and seed (the renderer averages each user's seeds).
    #[serde(default)]
    pub user_auroc: Vec<UserScore>,
    /// AUROC against target-window offset, mean over users, `model` = item label.
    #[serde(default)]
    pub offset_curves: Vec<CurvePoint>,
    /// Sampling rate in Hz (positive when there are curves).
    #[serde(default)]
    pub rate_hz: f64,
    /// The direction the user asked for about `earlier − later` item of every pair
    /// (`gaitcast report --compare --alternative`); two-sided by default.
    #[serde(default)]
    pub alternative: gaitcast_eval::Alternative,
    /// The configuration keys whose values differ between the items, one value per item.
    #[serde(default)]
    pub params: Vec<ParamRow>,
    /// When the data was read.
    #[serde(default)]
    pub generated_at: Option<String>,
}

/// One compared item, as it was resolved.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CompareItem {
    /// The item's unique name on the page (e.g. `tiny`, `sweep:rf[trees=2]`, `run 1a2b3c4d5e6f`).
    pub label: String,
    /// What the user typed.
    pub reference: String,
    /// How it was resolved: `experiment`, `experiment:model`, `sweep variant` or `run`.
    pub kind: String,
    /// The experiment its runs belong to.
    #[serde(default)]
    pub experiment: String,
    /// The model's name in the spec.
    #[serde(default)]
    pub model: String,
    /// Runs in the item, and how many of them failed.
    #[serde(default)]
    pub n_runs: usize,
    #[serde(default)]
    pub n_failed: usize,
    /// The dataset path, its fingerprint and the code version of the item's runs (joined with
    /// `, ` when its runs disagree).
    #[serde(default)]
    pub dataset: String,
    #[serde(default)]
    pub dataset_fingerprint: String,
    #[serde(default)]
    pub code_version: String,
    /// Whether the dataset is synthetic.
    #[serde(default)]
    pub synthetic: bool,
}

/// One configuration key (flattened path of the run config, e.g. `model.lr`) and its value in
/// each item, in item order (`None`: the item's runs lack the key).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ParamRow {
    pub key: String,
    pub values: Vec<Option<String>>,
}

/// The variants of one experiment's sweep and their scores.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SweepData {
    /// The experiment.
    pub experiment: String,
    /// The swept keys as the spec writes them (`tcn.lr`), in spec order.
    pub keys: Vec<String>,
    /// Every variant of every swept model.
    pub variants: Vec<SweepVariant>,
    /// Per-user AUROC at offset 0, `model` = the variant's label, per user and seed.
    #[serde(default)]
    pub user_auroc: Vec<UserScore>,
    /// The dataset path, fingerprint and code version, as on the experiment page.
    #[serde(default)]
    pub dataset: String,
    #[serde(default)]
    pub dataset_fingerprint: String,
    #[serde(default)]
    pub code_version: String,
    #[serde(default)]
    pub synthetic: bool,
    #[serde(default)]
    pub generated_at: Option<String>,
}

/// One variant of a sweep: a model with one value per swept key of that model.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SweepVariant {
    /// The model's name in the spec.
    pub model: String,
    /// The variant's unique name (e.g. `rf[trees=2, window=4]`).
    pub label: String,
    /// The swept keys of this model and their values (numbers are drawn on numeric axes, any
    /// other value on a categorical one).
    pub values: Vec<(String, serde_json::Value)>,
    /// Runs of the variant and how many failed.
    #[serde(default)]
    pub n_runs: usize,
    #[serde(default)]
    pub n_failed: usize,
}
