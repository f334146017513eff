//! The validated parts of a spec that are not the protocol: the datasets, the target window and
//! its edge rule, the folds, the predictions kept, a model entry.

use crate::model::ModelSpec;

/// The largest target-window half-width N accepted: 900 samples is 30 s at 30 Hz, far beyond
/// the paper's 2 s, and keeps a typo (`target-half: 6000`) from allocating gigabytes of logits.
pub const MAX_TARGET_HALF: usize = 900;

/// The dataset the models train on.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DatasetRef {
    /// Folder of the canonical dataset, relative to the workspace root (`data/hugadb-v1`).
    pub path: String,
    /// Input features, in model input order.
    pub features: Vec<String>,
}

/// A second dataset for external validation: every cross-validation run's model is also
/// scored on all of its users, with the same features.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TestDatasetRef {
    pub path: String,
}

/// How steps whose input window would begin before the sequence are treated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Edge {
    /// Only steps with a full input window are trained on and scored.
    FullWindow,
    /// Every step; the model sees the sequence start zero-padded.
    PadStart,
}

impl Edge {
    pub fn name(self) -> &'static str {
        match self {
            Edge::FullWindow => "full-window",
            Edge::PadStart => "pad-start",
        }
    }
}

/// The target window −N..=N and the edge rule.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Window {
    pub target_half: usize,
    pub edge: Edge,
}

/// How users are split for cross-validation.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Folds {
    LeaveOneUserOut,
    /// `k` folds over the users shuffled with `seed` (the data crate's `k_fold_by_user`).
    KFold {
        k: usize,
        seed: u64,
    },
    Explicit {
        train: Vec<String>,
        test: Vec<String>,
    },
    /// Some of leave-one-user-out's folds: one per listed user, each trained on every other
    /// user of the dataset. Its runs are the very runs of `LeaveOneUserOut` for those users
    /// (same fold descriptor, same ids), so a subset computed first is never computed again.
    LeaveOneUserOutSubset {
        test_users: Vec<String>,
    },
}

/// Which test sequences keep their per-step predictions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SequenceSelection {
    All,
    None,
    /// The first test sequence (by id) of each test user.
    First,
}

impl SequenceSelection {
    pub fn name(self) -> &'static str {
        match self {
            SequenceSelection::All => "all",
            SequenceSelection::None => "none",
            SequenceSelection::First => "first",
        }
    }
}

/// Which predictions a run keeps (metrics are always kept).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StorePredictions {
    /// Target-window offsets, sorted; a model that does not estimate an offset (the Random
    /// Forest estimates only 0) stores the ones it has.
    pub offsets: Vec<i64>,
    pub sequences: SequenceSelection,
}

impl StorePredictions {
    /// Nothing stored.
    pub fn none() -> Self {
        Self {
            offsets: Vec::new(),
            sequences: SequenceSelection::None,
        }
    }
}

/// A model entry as written (before sweeps).
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    pub name: String,
    pub spec: ModelSpec,
}
