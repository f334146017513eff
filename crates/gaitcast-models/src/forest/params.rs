//! Random Forest settings, their data-independent check, and the fit.

use super::grow::{RankedColumn, TrainData};
use super::pool::{parallel_map, thread_count};
use super::tree::RandomForest;
use super::{FOREST_FORMAT, ForestError, Result};
use gaitcast_data::Class;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// How many features a split considers (serialised as `"sqrt"`, `"log2"`, `"all"` or
/// `{"count": n}` in `forest.json`). The forest's own parameter: the spec has its twin for the
/// experiment YAML, and the runner converts one into the other.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MaxFeatures {
    /// `max(1, ⌊√n_features⌋)`, scikit-learn's default for classifiers.
    Sqrt,
    /// `max(1, ⌊log2 n_features⌋)`.
    Log2,
    /// Every feature (plain bagged CART).
    All,
    /// A fixed number, at most `n_features`.
    Count(usize),
}

impl MaxFeatures {
    /// The number of features for `n_features` columns, before the range check.
    pub fn count(self, n_features: usize) -> usize {
        match self {
            MaxFeatures::Sqrt => ((n_features as f64).sqrt().floor() as usize).max(1),
            MaxFeatures::Log2 => ((n_features as f64).log2().floor() as usize).max(1),
            MaxFeatures::All => n_features,
            MaxFeatures::Count(k) => k,
        }
    }

    /// [`count`](Self::count) when it is in `1..=n_features`.
    pub fn resolve(self, n_features: usize) -> Option<usize> {
        let k = self.count(n_features);
        (1..=n_features).contains(&k).then_some(k)
    }
}

/// The number of features a split considers among `n_features` columns.
pub(super) fn resolve_max_features(m: MaxFeatures, n_features: usize) -> Result<usize> {
    m.resolve(n_features)
        .ok_or_else(|| ForestError::InvalidParam {
            name: "max_features",
            reason: format!("{} is not in 1..={n_features}", m.count(n_features)),
        })
}

/// Random Forest settings, unchecked. [`ForestParams::check`] turns them into
/// [`ValidForestParams`], which fits. The defaults are the paper's reference (100 trees,
/// `min_samples_leaf` 5, `√n` features, bootstrap, seed 0, three classes).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ForestParams {
    pub n_trees: usize,
    pub max_features: MaxFeatures,
    /// Fewest distinct rows in a leaf.
    pub min_samples_leaf: usize,
    /// Fewest distinct rows in a node that may split (scikit-learn's default 2).
    pub min_samples_split: usize,
    /// Depth limit (the root is at depth 0); `None` grows until the other rules stop.
    pub max_depth: Option<usize>,
    /// Bootstrap rows per tree (`false`: every tree sees every row once).
    pub bootstrap: bool,
    /// Classes of the output; labels must be below it.
    pub n_classes: usize,
    pub seed: u64,
    /// Worker threads for fitting and prediction; `None` uses the available parallelism. Never
    /// changes the result.
    #[serde(default)]
    pub n_threads: Option<usize>,
}

impl Default for ForestParams {
    fn default() -> Self {
        Self {
            n_trees: 100,
            max_features: MaxFeatures::Sqrt,
            min_samples_leaf: 5,
            min_samples_split: 2,
            max_depth: None,
            bootstrap: true,
            n_classes: Class::ALL.len(),
            seed: 0,
            n_threads: None,
        }
    }
}

impl ForestParams {
    pub fn n_trees(mut self, n: usize) -> Self {
        self.n_trees = n;
        self
    }
    pub fn max_features(mut self, m: MaxFeatures) -> Self {
        self.max_features = m;
        self
    }
    pub fn min_samples_leaf(mut self, n: usize) -> Self {
        self.min_samples_leaf = n;
        self
    }
    pub fn min_samples_split(mut self, n: usize) -> Self {
        self.min_samples_split = n;
        self
    }
    pub fn max_depth(mut self, d: Option<usize>) -> Self {
        self.max_depth = d;
        self
    }
    pub fn bootstrap(mut self, b: bool) -> Self {
        self.bootstrap = b;
        self
    }
    pub fn n_classes(mut self, n: usize) -> Self {
        self.n_classes = n;
        self
    }
    pub fn seed(mut self, s: u64) -> Self {
        self.seed = s;
        self
    }
    pub fn n_threads(mut self, n: Option<usize>) -> Self {
        self.n_threads = n;
        self
    }

    /// Checks every setting that does not depend on the data.
    pub fn check(self) -> Result<ValidForestParams> {
        let bad = |name, reason: &str| {
            Err(ForestError::InvalidParam {
                name,
                reason: reason.to_string(),
            })
        };
        if self.n_trees == 0 {
            return bad("n_trees", "a forest needs at least one tree");
        }
        if self.min_samples_leaf == 0 {
            return bad("min_samples_leaf", "must be at least 1");
        }
        if self.min_samples_split < 2 {
            return bad("min_samples_split", "must be at least 2");
        }
        if self.max_depth == Some(0) {
            return bad("max_depth", "must be at least 1 (or none)");
        }
        if !(2..=u8::MAX as usize + 1).contains(&self.n_classes) {
            return bad("n_classes", "must be in 2..=256");
        }
        if let MaxFeatures::Count(0) = self.max_features {
            return bad("max_features", "must be at least 1");
        }
        if self.n_threads == Some(0) {
            return bad("n_threads", "must be at least 1 (or none for all cores)");
        }
        Ok(ValidForestParams(self))
    }
}

/// Checked [`ForestParams`]; the only way to fit a forest.
#[derive(Debug, Clone, PartialEq)]
pub struct ValidForestParams(pub(super) ForestParams);

impl ValidForestParams {
    pub fn params(&self) -> &ForestParams {
        &self.0
    }

    /// Fits a forest on the row-major matrix `x` (`y.len() × n_features`) and class indices `y`.
    pub fn fit(&self, x: &[f32], n_features: usize, y: &[usize]) -> Result<RandomForest> {
        let p = &self.0;
        let n = check_matrix("training data", x, n_features)?;
        if n != y.len() {
            return Err(ForestError::LengthMismatch {
                rows: n,
                labels: y.len(),
            });
        }
        if n >= u32::MAX as usize {
            return Err(ForestError::TooManyRows {
                rows: n,
                max: u32::MAX as usize - 1,
            });
        }
        if let Some((row, &label)) = y.iter().enumerate().find(|(_, l)| **l >= p.n_classes) {
            return Err(ForestError::LabelOutOfRange {
                row,
                label,
                n_classes: p.n_classes,
            });
        }
        let max_features = resolve_max_features(p.max_features, n_features)?;
        let threads = thread_count(p.n_threads);

        let columns = parallel_map(n_features, threads, |f| RankedColumn::new(x, n_features, f));
        let labels: Vec<u8> = y.iter().map(|&c| c as u8).collect();
        let mut master = ChaCha8Rng::seed_from_u64(p.seed);
        let seeds: Vec<u64> = (0..p.n_trees).map(|_| master.random()).collect();
        let data = TrainData {
            columns: &columns,
            labels: &labels,
            n_classes: p.n_classes,
            max_features,
            params: p,
        };
        let trees = parallel_map(p.n_trees, threads, |t| data.grow(seeds[t]));
        Ok(RandomForest {
            format: FOREST_FORMAT.to_string(),
            params: p.clone(),
            n_features,
            n_classes: p.n_classes,
            trees,
        })
    }
}

/// Checks a row-major matrix: non-empty, whole rows, finite values. Returns the row count.
pub(super) fn check_matrix(what: &'static str, x: &[f32], n_features: usize) -> Result<usize> {
    if n_features == 0 {
        return Err(ForestError::NoFeatures { what });
    }
    if !x.len().is_multiple_of(n_features) {
        return Err(ForestError::RaggedRows {
            what,
            len: x.len(),
            n_features,
        });
    }
    if x.is_empty() {
        return Err(ForestError::EmptyData { what });
    }
    if let Some(i) = x.iter().position(|v| !v.is_finite()) {
        return Err(ForestError::NonFinite {
            what,
            row: i / n_features,
            feature: i % n_features,
            value: x[i],
        });
    }
    Ok(x.len() / n_features)
}
