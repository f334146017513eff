//! The paper's Random Forest baseline (Sec. IV-E): handcrafted window features and a
//! Random Forest classifier with scikit-learn's semantics.
//!
//! # Features
//!
//! At step `k` with a full window of `window` samples (`k − window + 1 ..= k`, the paper uses
//! 60), each selected signal gives six features, in this order ([`STAT_NAMES`]): first, last,
//! minimum, maximum, mean and population standard deviation (numpy's default, `ddof = 0`). A row
//! holds `6 × n_signals` values, signal after signal. [`window_features`] computes them for every
//! step of one sequence; [`labelled_windows`] gathers them over many sequences with the class at
//! `k` as the label, skipping steps whose label is [`Label::Excluded`].
//!
//! # Classifier
//!
//! [`ForestParams`] (checked into [`ValidForestParams`], the only thing that can fit) grows
//! `n_trees` CART trees, each on a bootstrap sample of the rows, splitting on the Gini impurity
//! over `max_features` features drawn afresh at every node (`√n_features` by default, as
//! scikit-learn's `RandomForestClassifier`). The semantics follow scikit-learn 1.x:
//!
//! - a bootstrap sample draws `n` rows with replacement; a drawn row is a sample of the tree with
//!   its draw count as weight; class counts and impurities are weighted, while
//!   `min_samples_leaf` and `min_samples_split` count distinct rows;
//! - a node is a leaf when it is pure, has fewer than `min_samples_split` or
//!   `2 × min_samples_leaf` rows, is at `max_depth`, or no split leaves `min_samples_leaf` rows
//!   on both sides;
//! - the split search visits `max_features` features in random order and goes on past that
//!   number only while every feature visited was constant in the node; the threshold is the
//!   midpoint of two consecutive values of the node (rounded down to `f32`, so `x <= t` means
//!   what it means in `f64`), and a row goes left when `x <= t`;
//! - a leaf stores the weighted class counts of its rows; [`RandomForest::predict_proba`]
//!   averages the trees' leaf distributions, so each row sums to 1.
//!
//! Each tree has its own `ChaCha8Rng`, seeded from a sequence drawn from
//! `ChaCha8Rng::seed_from_u64(seed)`, so a fitted forest depends on the seed only: trees are
//! grown on `std::thread::scope` workers, and any thread count gives the same forest bit for bit
//! (the first `m` trees of a forest are also the forest of `m` trees).
//!
//! Trees are grown presorted: each feature is sorted once per fit (as ranks of its distinct
//! values), each tree keeps its in-bag rows as one list per feature in that order, and every
//! split partitions the lists stably, so a node's candidate thresholds come from a single pass
//! over a contiguous range, without sorting or float comparisons. On HuGaDB-sized data
//! (~180k rows × 12 features, 100 trees, 2 threads) a fit takes about 7–12 s where
//! scikit-learn 1.9 takes 40–55 s on the same rows.
//!
//! A fitted forest serialises with serde (JSON via [`RandomForest::to_json`]); integers carry the
//! leaf counts, so the round trip is exact, and loading checks the structure (indices in range,
//! children after parents) so that a damaged file cannot make prediction loop or panic.
//!
//! ```
//! use gaitcast_models::forest::ForestParams;
//! // Two features, two well separated classes.
//! let x = [0.0f32, 0.0, 0.1, 0.2, 5.0, 5.0, 5.2, 4.9];
//! let y = [0usize, 0, 1, 1];
//! let forest = ForestParams::default()
//!     .n_trees(10)
//!     .min_samples_leaf(1)
//!     .check()?
//!     .fit(&x, 2, &y)?;
//! let p = forest.predict_proba(&[5.1, 5.1])?;
//! assert!(p[1] > p[0]);
//! # Ok::<(), gaitcast_models::forest::ForestError>(())
//! ```
//!
//! The module is cut along that description: [`features`] (window statistics), [`params`]
//! (settings, their check and the fit), [`grow`] (the presorted CART grower), [`tree`] (fitted
//! trees and the forest, prediction, serde), [`pool`] (the scoped worker pool) and [`model`]
//! ([`ForestModel`]: a forest with the signals, window and statistics it reads, saved and
//! loaded as a model folder).

mod features;
mod grow;
pub mod model;
mod params;
mod pool;
mod tree;

pub use features::{
    LabelledWindows, WindowOrigin, feature_names, labelled_windows, window_features,
};
pub use model::{FOREST_CONFIG_FORMAT, FOREST_FILE, ForestModel, ForestSummary};
pub use params::{ForestParams, MaxFeatures, ValidForestParams};
pub use tree::{RandomForest, Tree};

/// The paper's input window, in samples.
pub const PAPER_WINDOW: usize = 60;

/// Features per signal.
pub const STATS_PER_SIGNAL: usize = 6;

/// The six per-signal statistics, in row order.
pub const STAT_NAMES: [&str; STATS_PER_SIGNAL] = ["first", "last", "min", "max", "mean", "std"];

/// The format tag of a serialised forest.
pub const FOREST_FORMAT: &str = "gaitcast-forest/1";

/// Marks a leaf in [`Tree`]'s `feature` array.
pub(crate) const LEAF: u32 = u32::MAX;

/// Below this many rows prediction stays on the calling thread.
pub(crate) const PARALLEL_PREDICT_MIN_ROWS: usize = 1024;

/// What can go wrong building features, fitting, predicting or loading a forest.
#[derive(Debug, thiserror::Error)]
pub enum ForestError {
    #[error("invalid parameter {name}: {reason}")]
    InvalidParam { name: &'static str, reason: String },
    #[error("{what}: no rows")]
    EmptyData { what: &'static str },
    #[error("{what}: rows have no features")]
    NoFeatures { what: &'static str },
    #[error("{what}: {len} values are not a whole number of rows of {n_features} features")]
    RaggedRows {
        what: &'static str,
        len: usize,
        n_features: usize,
    },
    #[error("{rows} feature rows but {labels} labels")]
    LengthMismatch { rows: usize, labels: usize },
    #[error("{what}: row {row}, feature {feature} is {value}, not a finite number")]
    NonFinite {
        what: &'static str,
        row: usize,
        feature: usize,
        value: f32,
    },
    #[error("label {label} at row {row} is not below n_classes = {n_classes}")]
    LabelOutOfRange {
        row: usize,
        label: usize,
        n_classes: usize,
    },
    #[error("{rows} training rows are more than the {max} this forest supports")]
    TooManyRows { rows: usize, max: usize },
    #[error("window features: {0}")]
    Window(String),
    #[error("sequence {id}: {reason}")]
    Sequence { id: String, reason: String },
    #[error("forest JSON: {0}")]
    Json(#[from] serde_json::Error),
    #[error("corrupt forest: {0}")]
    Corrupt(String),
}

pub type Result<T, E = ForestError> = std::result::Result<T, E>;

#[cfg(test)]
mod tests;
