//! What training records: the epoch log, the summary stored with a model, and the fit check
//! that flags a model that did not learn.

use super::*;

/// One line of the training log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochLog {
    /// 1-based.
    pub epoch: usize,
    /// Mean cross-entropy per (step, offset) target over the epoch's batches.
    pub train_loss: f64,
    /// The same on the validation sequences (no dropout, no augmentation).
    pub val_loss: Option<f64>,
    /// One-vs-rest macro AUROC at offset 0 on the validation sequences.
    pub val_auroc0: Option<f64>,
    /// Wall-clock seconds of the epoch, validation included.
    pub seconds: f64,
    /// Optimiser steps taken.
    pub steps: usize,
    /// Whether this epoch is the best so far (its weights are kept).
    pub best: bool,
}

/// The log of a training run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainLog {
    pub epochs: Vec<EpochLog>,
    /// The epoch whose weights were returned; `Some(0)` for a fine-tune that kept its starting
    /// weights.
    pub best_epoch: Option<usize>,
    pub stopped_early: bool,
    /// The training stopped at [`super::Training::pause_after`]'s epoch and has epochs left: it
    /// continues from its checkpoint.
    #[serde(default)]
    pub paused: bool,
    /// A fine-tune's starting weights on the validation sequences, before the first step (the
    /// baseline its epochs must beat); `None` for training from scratch or without validation.
    #[serde(default)]
    pub start: Option<StartEval>,
}

/// Validation loss and AUROC at offset 0 of the weights a fine-tune starts from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StartEval {
    pub val_loss: Option<f64>,
    pub val_auroc0: Option<f64>,
}

/// What a fine-tuned model started from, stored in its [`TrainingSummary`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FineTuneStart {
    /// The starting model's own summary (itself fine-tuned, for a chain of fine-tunes), when it
    /// has one.
    pub training: Option<Box<TrainingSummary>>,
    /// The starting weights on this fine-tune's validation sequences.
    pub val_loss: Option<f64>,
    pub val_auroc0: Option<f64>,
}

/// How a model was trained, stored with it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingSummary {
    pub config: TrainConfig,
    pub train_sequences: usize,
    pub val_sequences: usize,
    pub train_users: Vec<String>,
    pub val_users: Vec<String>,
    pub epochs_run: usize,
    pub best_epoch: Option<usize>,
    pub best_val_loss: Option<f64>,
    pub best_val_auroc0: Option<f64>,
    /// Set when the model was fine-tuned from another one (`config` is then the fine-tune's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fine_tuned_from: Option<FineTuneStart>,
    /// Whether the kept weights learned anything (absent in models trained before the check).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fit_check: Option<FitCheck>,
}

/// A kept model's training loss below this fraction of the constant predictor's loss counts as
/// learning. A sanity floor, not a tuned threshold: a model that learned the walking modes sits
/// far below it (HuGaDB TCNs end near 0.3–0.5 of it).
pub const LEARNED_LOSS_RATIO: f64 = 0.9;
/// A kept model's validation AUROC at offset 0 below this counts as not learned (chance is 0.5).
pub const LEARNED_VAL_AUROC: f64 = 0.7;

/// Whether a trained model learned: its kept epoch's training loss against the loss of the best
/// constant predictor (the entropy of the training targets' class frequencies), and its
/// validation AUROC at offset 0. A model that fails either is flagged, never silently reported.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitCheck {
    /// Cross-entropy (nats) of predicting the training class frequencies everywhere.
    pub chance_loss: f64,
    /// The kept epoch's training loss; `None` when a fine-tune kept its starting weights.
    pub train_loss: Option<f64>,
    pub val_auroc0: Option<f64>,
    pub learned: bool,
    /// Why it is flagged (empty when learned).
    pub reasons: Vec<String>,
}

impl FitCheck {
    /// Judges a kept epoch: `train_loss` against `chance_loss`, and `val_auroc0`.
    pub fn judge(chance_loss: f64, train_loss: Option<f64>, val_auroc0: Option<f64>) -> Self {
        let mut reasons = Vec::new();
        if let Some(l) = train_loss
            && l >= LEARNED_LOSS_RATIO * chance_loss
        {
            reasons.push(format!(
                "training loss {l:.3} is not below {LEARNED_LOSS_RATIO} × the constant \
                 predictor's {chance_loss:.3}"
            ));
        }
        if let Some(a) = val_auroc0
            && a < LEARNED_VAL_AUROC
        {
            reasons.push(format!(
                "validation AUROC at offset 0 is {a:.3} (< {LEARNED_VAL_AUROC})"
            ));
        }
        Self {
            chance_loss,
            train_loss,
            val_auroc0,
            learned: reasons.is_empty(),
            reasons,
        }
    }
}

/// The entropy (nats) of the class frequencies of every target: the loss of the best constant
/// predictor. 0 when there is no target.
pub(super) fn chance_loss(prepared: &[Prepared], classes: usize) -> f64 {
    let mut counts = vec![0usize; classes];
    for p in prepared {
        for &c in &p.targets {
            if c >= 0 && (c as usize) < classes {
                counts[c as usize] += 1;
            }
        }
    }
    let total: usize = counts.iter().sum();
    if total == 0 {
        return 0.0;
    }
    counts
        .iter()
        .filter(|&&n| n > 0)
        .map(|&n| {
            let f = n as f64 / total as f64;
            -f * f.ln()
        })
        .sum()
}
