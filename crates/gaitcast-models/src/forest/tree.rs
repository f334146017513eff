//! Fitted trees and the forest: flat node arrays, prediction, and the checked serde form.

use super::params::{ForestParams, check_matrix};
use super::pool::{parallel_map, thread_count};
use super::{FOREST_FORMAT, ForestError, LEAF, PARALLEL_PREDICT_MIN_ROWS, Result};
use serde::{Deserialize, Serialize};

/// One fitted tree, as flat arrays (node 0 is the root; children come after their parent).
///
/// For a split node `i`, rows with `x[feature[i]] <= threshold[i]` go to `left[i]`, the others
/// to `right[i]`. A leaf has `feature[i] == u32::MAX` and `left[i]` is its leaf index `l`, whose
/// weighted class counts are `leaf_counts[l·n_classes..(l+1)·n_classes]`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "TreeRepr")]
pub struct Tree {
    pub(super) feature: Vec<u32>,
    pub(super) threshold: Vec<f32>,
    pub(super) left: Vec<u32>,
    pub(super) right: Vec<u32>,
    /// Weighted (bootstrap-count) class counts per leaf.
    pub(super) leaf_counts: Vec<u32>,
    /// Distinct training rows per leaf.
    pub(super) leaf_samples: Vec<u32>,
    /// `leaf_counts` normalised per leaf; derived, not serialised.
    #[serde(skip_serializing)]
    pub(super) leaf_proba: Vec<f32>,
}

/// The serialised form of [`Tree`], checked on the way in.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TreeRepr {
    feature: Vec<u32>,
    threshold: Vec<f32>,
    left: Vec<u32>,
    right: Vec<u32>,
    leaf_counts: Vec<u32>,
    leaf_samples: Vec<u32>,
}

impl TryFrom<TreeRepr> for Tree {
    type Error = String;

    fn try_from(r: TreeRepr) -> Result<Self, String> {
        let n = r.feature.len();
        if n == 0 {
            return Err("a tree has no nodes".into());
        }
        if r.threshold.len() != n || r.left.len() != n || r.right.len() != n {
            return Err("node arrays differ in length".into());
        }
        let n_leaves = r.leaf_samples.len();
        if n_leaves == 0 || !r.leaf_counts.len().is_multiple_of(n_leaves) {
            return Err(format!(
                "{} leaf counts for {n_leaves} leaves",
                r.leaf_counts.len()
            ));
        }
        let k = r.leaf_counts.len() / n_leaves;
        let mut seen = vec![false; n_leaves];
        for i in 0..n {
            if r.feature[i] == LEAF {
                let l = r.left[i] as usize;
                if l >= n_leaves || std::mem::replace(&mut seen[l], true) {
                    return Err(format!("node {i}: leaf index {l} out of range or repeated"));
                }
            } else {
                let (a, b) = (r.left[i] as usize, r.right[i] as usize);
                if a <= i || b <= i || a >= n || b >= n || a == b {
                    return Err(format!("node {i}: children {a}, {b} out of order or range"));
                }
                if !r.threshold[i].is_finite() {
                    return Err(format!("node {i}: threshold is not finite"));
                }
            }
        }
        if seen.iter().any(|s| !s) {
            return Err("a leaf is not reached by any node".into());
        }
        if r.leaf_counts
            .chunks_exact(k)
            .any(|c| c.iter().all(|&v| v == 0))
        {
            return Err("a leaf has no weight".into());
        }
        let mut tree = Tree {
            feature: r.feature,
            threshold: r.threshold,
            left: r.left,
            right: r.right,
            leaf_counts: r.leaf_counts,
            leaf_samples: r.leaf_samples,
            leaf_proba: Vec::new(),
        };
        tree.finish(k);
        Ok(tree)
    }
}

impl Tree {
    pub(super) fn push_leaf(&mut self, totals: &[u64], samples: usize) {
        let leaf = self.leaf_samples.len() as u32;
        self.feature.push(LEAF);
        self.threshold.push(0.0);
        self.left.push(leaf);
        self.right.push(leaf);
        // A weight is at most the row count, which fits u32 (checked in `fit`).
        self.leaf_counts.extend(totals.iter().map(|&t| t as u32));
        self.leaf_samples.push(samples as u32);
    }

    pub(super) fn push_split(&mut self, feature: usize, threshold: f32) {
        self.feature.push(feature as u32);
        self.threshold.push(threshold);
        // Patched when the children are built.
        self.left.push(0);
        self.right.push(0);
    }

    /// Builds the normalised leaf distributions.
    pub(super) fn finish(&mut self, n_classes: usize) {
        self.leaf_proba = self
            .leaf_counts
            .chunks_exact(n_classes)
            .flat_map(|c| {
                let total: f64 = c.iter().map(|&v| f64::from(v)).sum();
                c.iter().map(move |&v| (f64::from(v) / total) as f32)
            })
            .collect();
    }

    pub(super) fn n_classes(&self) -> usize {
        self.leaf_counts.len() / self.leaf_samples.len().max(1)
    }

    /// Number of nodes, splits and leaves together.
    pub fn n_nodes(&self) -> usize {
        self.feature.len()
    }

    pub fn n_leaves(&self) -> usize {
        self.leaf_samples.len()
    }

    /// Distinct training rows in each leaf.
    pub fn leaf_samples(&self) -> &[u32] {
        &self.leaf_samples
    }

    /// Depth of the deepest leaf (a single leaf has depth 0).
    pub fn depth(&self) -> usize {
        let mut depth = vec![0usize; self.n_nodes()];
        let mut max = 0;
        for i in 0..self.n_nodes() {
            if self.feature[i] != LEAF {
                let d = depth[i] + 1;
                depth[self.left[i] as usize] = d;
                depth[self.right[i] as usize] = d;
                max = max.max(d);
            }
        }
        max
    }

    /// The leaf index that `row` reaches.
    fn leaf_of(&self, row: &[f32]) -> usize {
        let mut i = 0;
        loop {
            let f = self.feature[i];
            if f == LEAF {
                return self.left[i] as usize;
            }
            i = if row[f as usize] <= self.threshold[i] {
                self.left[i]
            } else {
                self.right[i]
            } as usize;
        }
    }

    /// The class distribution (`k` classes) of the leaf that `row` reaches; `row` holds the
    /// forest's `n_features` values (checked by the callers).
    fn leaf_proba_k(&self, row: &[f32], k: usize) -> &[f32] {
        let l = self.leaf_of(row);
        &self.leaf_proba[l * k..(l + 1) * k]
    }
}

/// A fitted Random Forest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "ForestRepr")]
pub struct RandomForest {
    pub(super) format: String,
    pub(super) params: ForestParams,
    pub(super) n_features: usize,
    pub(super) n_classes: usize,
    pub(super) trees: Vec<Tree>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ForestRepr {
    format: String,
    params: ForestParams,
    n_features: usize,
    n_classes: usize,
    trees: Vec<Tree>,
}

impl TryFrom<ForestRepr> for RandomForest {
    type Error = String;

    fn try_from(r: ForestRepr) -> Result<Self, String> {
        if r.format != FOREST_FORMAT {
            return Err(format!("format {:?}, expected {FOREST_FORMAT:?}", r.format));
        }
        let params = r.params.check().map_err(|e| e.to_string())?;
        if r.n_classes != params.params().n_classes {
            return Err("n_classes differs from the parameters".into());
        }
        if r.n_features == 0 || r.trees.is_empty() {
            return Err("no features or no trees".into());
        }
        for (t, tree) in r.trees.iter().enumerate() {
            if tree.n_classes() != r.n_classes {
                return Err(format!(
                    "tree {t}: leaves do not hold {} classes",
                    r.n_classes
                ));
            }
            if tree
                .feature
                .iter()
                .any(|&f| f != LEAF && f as usize >= r.n_features)
            {
                return Err(format!(
                    "tree {t}: a split uses a feature beyond {}",
                    r.n_features
                ));
            }
        }
        Ok(RandomForest {
            format: r.format,
            params: params.0,
            n_features: r.n_features,
            n_classes: r.n_classes,
            trees: r.trees,
        })
    }
}

impl RandomForest {
    /// The parameters it was fitted with.
    pub fn params(&self) -> &ForestParams {
        &self.params
    }

    pub fn n_features(&self) -> usize {
        self.n_features
    }

    pub fn n_classes(&self) -> usize {
        self.n_classes
    }

    pub fn trees(&self) -> &[Tree] {
        &self.trees
    }

    /// Sets the worker threads used by prediction (the fitted trees do not change).
    pub fn set_threads(&mut self, n_threads: Option<usize>) -> Result<()> {
        if n_threads == Some(0) {
            return Err(ForestError::InvalidParam {
                name: "n_threads",
                reason: "must be at least 1 (or none for all cores)".into(),
            });
        }
        self.params.n_threads = n_threads;
        Ok(())
    }

    /// Class probabilities of the row-major rows `x`: `rows × n_classes`, row-major, each row
    /// the mean of the trees' leaf distributions (so it sums to 1 up to rounding).
    pub fn predict_proba(&self, x: &[f32]) -> Result<Vec<f32>> {
        let n = check_matrix("prediction input", x, self.n_features)?;
        let k = self.n_classes;
        let threads = if n < PARALLEL_PREDICT_MIN_ROWS {
            1
        } else {
            thread_count(self.params.n_threads)
        };
        let chunk_rows = n.div_ceil(threads * 4).max(1);
        let n_chunks = n.div_ceil(chunk_rows);
        let parts = parallel_map(n_chunks, threads, |c| {
            let rows = &x
                [c * chunk_rows * self.n_features..((c + 1) * chunk_rows).min(n) * self.n_features];
            self.proba_rows(rows)
        });
        let out: Vec<f32> = parts.into_iter().flatten().collect();
        debug_assert_eq!(out.len(), n * k);
        Ok(out)
    }

    fn proba_rows(&self, rows: &[f32]) -> Vec<f32> {
        let k = self.n_classes;
        let n = rows.len() / self.n_features;
        let mut acc = vec![0.0f64; n * k];
        for tree in &self.trees {
            for (row, a) in rows
                .chunks_exact(self.n_features)
                .zip(acc.chunks_exact_mut(k))
            {
                for (a, &p) in a.iter_mut().zip(tree.leaf_proba_k(row, k)) {
                    *a += f64::from(p);
                }
            }
        }
        let scale = 1.0 / self.trees.len() as f64;
        acc.into_iter().map(|a| (a * scale) as f32).collect()
    }

    /// The most probable class of each row (ties to the lowest index).
    pub fn predict(&self, x: &[f32]) -> Result<Vec<usize>> {
        let proba = self.predict_proba(x)?;
        Ok(proba
            .chunks_exact(self.n_classes)
            .map(|row| {
                let mut best = 0;
                for (c, &p) in row.iter().enumerate() {
                    if p > row[best] {
                        best = c;
                    }
                }
                best
            })
            .collect())
    }

    /// JSON text of the fitted forest.
    pub fn to_json(&self) -> Result<String> {
        Ok(serde_json::to_string(self)?)
    }

    /// Reads and checks a forest written by [`RandomForest::to_json`].
    pub fn from_json(text: &str) -> Result<Self> {
        serde_json::from_str(text).map_err(|e| {
            if e.is_data() {
                ForestError::Corrupt(e.to_string())
            } else {
                ForestError::Json(e)
            }
        })
    }
}
