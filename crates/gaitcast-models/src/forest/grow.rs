//! Growing one tree: presorted CART on ranked columns (see the module doc of [`super`]).

use super::params::ForestParams;
use super::tree::Tree;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// One feature of the training set, sorted once per fit.
pub(super) struct RankedColumn {
    /// Rows in ascending order of the feature's value.
    order: Vec<u32>,
    /// The rank (index into `values`) of each row of `order`.
    order_rank: Vec<u32>,
    /// Distinct values, ascending.
    values: Vec<f32>,
}

impl RankedColumn {
    pub(super) fn new(x: &[f32], n_features: usize, f: usize) -> Self {
        let col: Vec<f32> = x.iter().skip(f).step_by(n_features).copied().collect();
        let mut order: Vec<u32> = (0..col.len() as u32).collect();
        // Stable, so equal values keep row order (any order would do: ties share a rank).
        order.sort_by(|&a, &b| col[a as usize].total_cmp(&col[b as usize]));
        let mut order_rank = Vec::with_capacity(col.len());
        let mut values: Vec<f32> = Vec::new();
        for &i in &order {
            let v = col[i as usize];
            // −0 and +0 are one value.
            if values.last() != Some(&v) {
                values.push(v);
            }
            order_rank.push((values.len() - 1) as u32);
        }
        Self {
            order,
            order_rank,
            values,
        }
    }
}

pub(super) struct TrainData<'a> {
    pub(super) columns: &'a [RankedColumn],
    pub(super) labels: &'a [u8],
    pub(super) n_classes: usize,
    pub(super) max_features: usize,
    pub(super) params: &'a ForestParams,
}

/// The best split found so far in a node.
struct Best {
    feature: usize,
    /// Rank of the last value going left.
    lo: u32,
    /// Rank of the first value going right.
    hi: u32,
    /// Rows going left.
    n_left: usize,
    proxy: f64,
}

/// A node waiting to be built: its rows are the range `start..end` of every feature's list.
struct Pending {
    start: usize,
    end: usize,
    depth: usize,
    /// The parent's node index and whether this is its right child.
    parent: Option<(usize, bool)>,
    /// The feature whose list holds the node's rows. `None`: every list does; `Some(f)`: only
    /// list `f` (the parent's split feature), the node being a leaf for sure.
    only_list: Option<usize>,
}

/// Bits of a sort key below the rank: the bootstrap weight, then the class.
const KEY_CLASS_BITS: u32 = 8;
const KEY_WEIGHT_BITS: u32 = 32 - KEY_CLASS_BITS;

/// One tree's working state.
///
/// Every feature keeps the tree's in-bag rows as a list sorted by that feature, and every node
/// owns the same range `start..end` of each list. A split finds its thresholds by one pass over
/// a candidate's range (no sorting, no scattered reads), then partitions every list stably, so
/// that both children's ranges stay sorted (the classic presorted CART).
struct Grower<'a> {
    data: &'a TrainData<'a>,
    rng: ChaCha8Rng,
    /// Per feature, per in-bag row in that feature's order: `rank << 32 | weight << 8 | class`.
    keys: Vec<Vec<u64>>,
    /// The training row of each entry of `keys`.
    ids: Vec<Vec<u32>>,
    /// One bit per training row: goes to the left child of the split being applied.
    goes_left: Vec<u64>,
    scratch_keys: Vec<u64>,
    scratch_ids: Vec<u32>,
    feature_order: Vec<usize>,
    totals: Vec<u64>,
    left: Vec<u64>,
}

impl<'a> TrainData<'a> {
    pub(super) fn grow(&'a self, seed: u64) -> Tree {
        let p = self.params;
        let n = self.labels.len();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut weight = vec![0u32; n];
        if p.bootstrap {
            for _ in 0..n {
                weight[rng.random_range(0..n)] += 1;
            }
        } else {
            weight.fill(1);
        }
        // A row is drawn 2^24 times only from ≥ 2^24 rows, and even then with a probability
        // below 1 / (2^24)!: the packed key holds any weight this forest will meet.
        assert!(
            weight.iter().all(|&w| w < 1 << KEY_WEIGHT_BITS),
            "bootstrap weight beyond the sort key's 24 bits"
        );
        let packed: Vec<u32> = weight
            .iter()
            .zip(self.labels)
            .map(|(&w, &c)| w << KEY_CLASS_BITS | u32::from(c))
            .collect();
        let in_bag = weight.iter().filter(|&&w| w > 0).count();
        let mut keys = Vec::with_capacity(self.columns.len());
        let mut ids = Vec::with_capacity(self.columns.len());
        for col in self.columns {
            let mut k = Vec::with_capacity(in_bag);
            let mut id = Vec::with_capacity(in_bag);
            for (&s, &r) in col.order.iter().zip(&col.order_rank) {
                let pw = packed[s as usize];
                if pw >> KEY_CLASS_BITS > 0 {
                    k.push(u64::from(r) << 32 | u64::from(pw));
                    id.push(s);
                }
            }
            keys.push(k);
            ids.push(id);
        }
        let mut g = Grower {
            data: self,
            rng,
            keys,
            ids,
            goes_left: vec![0; n.div_ceil(64)],
            scratch_keys: vec![0; in_bag],
            scratch_ids: vec![0; in_bag],
            feature_order: (0..self.columns.len()).collect(),
            totals: vec![0; self.n_classes],
            left: vec![0; self.n_classes],
        };
        g.grow(in_bag)
    }
}

impl Grower<'_> {
    fn grow(&mut self, in_bag: usize) -> Tree {
        let p = self.data.params;
        let min_split = p.min_samples_split.max(2 * p.min_samples_leaf);
        let mut tree = Tree::default();
        let mut stack = vec![Pending {
            start: 0,
            end: in_bag,
            depth: 0,
            parent: None,
            only_list: None,
        }];
        while let Some(node) = stack.pop() {
            let id = tree.feature.len();
            if let Some((parent, right)) = node.parent {
                if right {
                    tree.right[parent] = id as u32;
                } else {
                    tree.left[parent] = id as u32;
                }
            }
            self.totals.fill(0);
            for &key in &self.keys[node.only_list.unwrap_or(0)][node.start..node.end] {
                self.totals[(key & 0xff) as usize] += (key as u32 >> KEY_CLASS_BITS) as u64;
            }
            let count = node.end - node.start;
            let pure = self.totals.iter().filter(|&&t| t > 0).count() <= 1;
            let at_depth = p.max_depth.is_some_and(|d| node.depth >= d);
            let best = if pure || at_depth || count < min_split || node.only_list.is_some() {
                None
            } else {
                self.best_split(node.start, node.end)
            };
            let Some(best) = best else {
                tree.push_leaf(&self.totals, count);
                continue;
            };
            let mid = node.start + best.n_left;
            // Children that cannot split need only the split feature's list, already in order.
            let depth = node.depth + 1;
            let leaves = p.max_depth.is_some_and(|d| depth >= d)
                || (best.n_left < min_split && count - best.n_left < min_split);
            let only_list = if leaves {
                Some(best.feature)
            } else {
                self.partition(node.start, node.end, &best);
                None
            };
            let values = &self.data.columns[best.feature].values;
            tree.push_split(
                best.feature,
                threshold(values[best.lo as usize], values[best.hi as usize]),
            );
            // Right pushed first so that the left child is built (and numbered) first.
            stack.push(Pending {
                start: mid,
                end: node.end,
                depth,
                parent: Some((id, true)),
                only_list,
            });
            stack.push(Pending {
                start: node.start,
                end: mid,
                depth,
                parent: Some((id, false)),
                only_list,
            });
        }
        tree.finish(self.data.n_classes);
        tree
    }

    /// Applies `best` to the range `start..end` of every feature's list: a stable partition,
    /// left rows first. The split feature's list is already in that order.
    fn partition(&mut self, start: usize, end: usize, best: &Best) {
        let left_ids = &self.ids[best.feature][start..start + best.n_left];
        for &s in left_ids {
            self.goes_left[s as usize / 64] |= 1 << (s % 64);
        }
        for f in 0..self.keys.len() {
            if f == best.feature {
                continue;
            }
            let keys = &mut self.keys[f][start..end];
            let ids = &mut self.ids[f][start..end];
            let spill_keys = &mut self.scratch_keys[..keys.len()];
            let spill_ids = &mut self.scratch_ids[..keys.len()];
            let (mut l, mut r) = (0, 0);
            // Branch-free: the side is a coin flip to the branch predictor. Writing at `l ≤ i`
            // only overwrites entries already read.
            for i in 0..keys.len() {
                let (k, s) = (keys[i], ids[i]);
                let go = (self.goes_left[s as usize / 64] >> (s % 64) & 1) as usize;
                keys[l] = k;
                ids[l] = s;
                spill_keys[r] = k;
                spill_ids[r] = s;
                l += go;
                r += 1 - go;
            }
            debug_assert_eq!(l, best.n_left);
            keys[l..].copy_from_slice(&spill_keys[..r]);
            ids[l..].copy_from_slice(&spill_ids[..r]);
        }
        let left_ids = &self.ids[best.feature][start..start + best.n_left];
        for &s in left_ids {
            self.goes_left[s as usize / 64] = 0;
        }
    }

    /// The best Gini split of the node `start..end`, scikit-learn's way (see the module doc).
    fn best_split(&mut self, start: usize, end: usize) -> Option<Best> {
        let n_features = self.feature_order.len();
        let mut best: Option<Best> = None;
        let mut non_constant = 0;
        // Feature `i` is the (i+1)-th visited.
        for i in 0..n_features {
            if i >= self.data.max_features && non_constant > 0 {
                break;
            }
            let j = self.rng.random_range(i..n_features);
            self.feature_order.swap(i, j);
            let f = self.feature_order[i];
            if self.scan(f, start, end, &mut best) {
                non_constant += 1;
            }
        }
        best
    }

    /// Scans the thresholds of feature `f` in the node, updating `best`. Returns whether the
    /// feature is non-constant there.
    fn scan(&mut self, f: usize, start: usize, end: usize, best: &mut Option<Best>) -> bool {
        let keys = &self.keys[f][start..end];
        let count = keys.len();
        if keys[0] >> 32 == keys[count - 1] >> 32 {
            return false;
        }
        let min_leaf = self.data.params.min_samples_leaf;
        let total_w: u64 = self.totals.iter().sum();
        let left = &mut self.left;
        left.fill(0);
        let mut left_w = 0u64;
        for pos in 0..count - 1 {
            let key = keys[pos];
            let w = u64::from(key as u32 >> KEY_CLASS_BITS);
            left[(key & 0xff) as usize] += w;
            left_w += w;
            let r = (key >> 32) as u32;
            let r_next = (keys[pos + 1] >> 32) as u32;
            let n_left = pos + 1;
            if r == r_next || n_left < min_leaf {
                continue;
            }
            if count - n_left < min_leaf {
                break;
            }
            // scikit-learn's Gini proxy, up to a constant: Σ L²/W_L + Σ R²/W_R.
            let right_w = total_w - left_w;
            let (mut sl, mut sr) = (0.0f64, 0.0f64);
            for (&l, &t) in left.iter().zip(&self.totals) {
                let l = l as f64;
                let r = (t as f64) - l;
                sl += l * l;
                sr += r * r;
            }
            let proxy = sl / left_w as f64 + sr / right_w as f64;
            if best.as_ref().is_none_or(|b| proxy > b.proxy) {
                *best = Some(Best {
                    feature: f,
                    lo: r,
                    hi: r_next,
                    n_left,
                    proxy,
                });
            }
        }
        true
    }
}

/// The split threshold between two consecutive values `lo < hi`: their midpoint, computed
/// exactly in `f64` and rounded down to `f32`, so that for every `f32` x, `x <= t` holds exactly
/// when `x <= (lo + hi) / 2` (scikit-learn's test in `f64`), and `lo <= t < hi`.
pub(super) fn threshold(lo: f32, hi: f32) -> f32 {
    let mid = (f64::from(lo) + f64::from(hi)) / 2.0;
    let t = mid as f32;
    if f64::from(t) > mid { t.next_down() } else { t }
}
