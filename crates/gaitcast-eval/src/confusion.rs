//! Confusion matrices: counts of (true class, predicted class), and their row-normalised form.
//!
//! Rows are the true class and columns the predicted class, as in scikit-learn's
//! `confusion_matrix(y_true, y_pred, labels=range(n_classes))`. The prediction from a score row
//! is its argmax, with ties going to the lowest class index (`numpy.argmax`).
//! [`ConfusionMatrix::row_normalized`] divides each row by its total, so entry `(i, j)` is the
//! fraction of class-`i` samples predicted as `j` (recall on the diagonal); a class with no
//! samples gives a row of zeros, as scikit-learn's `normalize="true"` does.

use serde::{Deserialize, Serialize};

use crate::error::{EvalError, Result};
use crate::probs::{argmax_unchecked, check_matrix};

/// Counts of (true, predicted) class pairs; `counts[truth][predicted]`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ConfusionMatrix {
    /// `n_classes × n_classes` counts, rows = true class, columns = predicted class.
    pub counts: Vec<Vec<u64>>,
}

impl ConfusionMatrix {
    /// Number of classes (rows).
    pub fn n_classes(&self) -> usize {
        self.counts.len()
    }

    /// Total number of samples counted.
    pub fn total(&self) -> u64 {
        self.counts.iter().flatten().sum()
    }

    /// Fraction of samples on the diagonal; `None` for an empty matrix.
    pub fn accuracy(&self) -> Option<f64> {
        let total = self.total();
        if total == 0 {
            return None;
        }
        let diagonal: u64 = (0..self.n_classes()).map(|i| self.counts[i][i]).sum();
        Some(diagonal as f64 / total as f64)
    }

    /// Each row divided by its total; rows of classes without samples are all zeros.
    pub fn row_normalized(&self) -> Vec<Vec<f64>> {
        self.counts
            .iter()
            .map(|row| {
                let total: u64 = row.iter().sum();
                row.iter()
                    .map(|&c| {
                        if total == 0 {
                            0.0
                        } else {
                            c as f64 / total as f64
                        }
                    })
                    .collect()
            })
            .collect()
    }
}

/// Confusion matrix of predicted class indices against true ones.
///
/// Errors when `n_classes` is zero, the slices differ in length, or an index is `>= n_classes`.
/// Empty input gives a matrix of zeros.
pub fn confusion_from_predictions(
    truth: &[usize],
    predicted: &[usize],
    n_classes: usize,
) -> Result<ConfusionMatrix> {
    if n_classes == 0 {
        return Err(EvalError::TooFewClasses {
            what: "n_classes",
            n_classes,
            min: 1,
        });
    }
    if truth.len() != predicted.len() {
        return Err(EvalError::LengthMismatch {
            what: "predicted",
            expected: truth.len(),
            found: predicted.len(),
        });
    }
    let mut counts = vec![vec![0u64; n_classes]; n_classes];
    for (index, (&t, &p)) in truth.iter().zip(predicted).enumerate() {
        for (what, label) in [("truth", t), ("predicted", p)] {
            if label >= n_classes {
                return Err(EvalError::LabelOutOfRange {
                    what,
                    index,
                    label,
                    n_classes,
                });
            }
        }
        counts[t][p] += 1;
    }
    Ok(ConfusionMatrix { counts })
}

/// Confusion matrix of the argmax of each score row (flat `n_samples × n_classes`) against the
/// labels.
///
/// Errors when `n_classes` is zero, the matrix is ragged, holds a non-finite value or has not one
/// row per label, or a label is `>= n_classes`.
pub fn confusion_matrix(
    probs: &[f32],
    n_classes: usize,
    labels: &[usize],
) -> Result<ConfusionMatrix> {
    let n_rows = check_matrix("probs", probs, n_classes)?;
    if n_rows != labels.len() {
        return Err(EvalError::LengthMismatch {
            what: "labels",
            expected: n_rows,
            found: labels.len(),
        });
    }
    let predicted: Vec<usize> = probs
        .chunks_exact(n_classes)
        .map(argmax_unchecked)
        .collect();
    confusion_from_predictions(labels, &predicted, n_classes)
}

/// [`confusion_matrix`] over an array of rows, e.g. `&[[f32; 3]]`.
pub fn confusion_matrix_rows<const K: usize>(
    probs: &[[f32; K]],
    labels: &[usize],
) -> Result<ConfusionMatrix> {
    confusion_matrix(probs.as_flattened(), K, labels)
}

/// [`confusion_matrix`] with optional labels: rows labelled `None` are not counted (and their
/// scores are not checked).
pub fn confusion_matrix_masked(
    probs: &[f32],
    n_classes: usize,
    labels: &[Option<usize>],
) -> Result<ConfusionMatrix> {
    if n_classes == 0 {
        return Err(EvalError::TooFewClasses {
            what: "probs",
            n_classes,
            min: 1,
        });
    }
    if !probs.len().is_multiple_of(n_classes) {
        return Err(EvalError::RaggedRows {
            what: "probs",
            len: probs.len(),
            n_classes,
        });
    }
    let n_rows = probs.len() / n_classes;
    if n_rows != labels.len() {
        return Err(EvalError::LengthMismatch {
            what: "labels",
            expected: n_rows,
            found: labels.len(),
        });
    }
    let mut truth = Vec::with_capacity(n_rows);
    let mut predicted = Vec::with_capacity(n_rows);
    for (index, (row, label)) in probs.chunks_exact(n_classes).zip(labels).enumerate() {
        let Some(label) = *label else { continue };
        if let Some(c) = row.iter().position(|v| !v.is_finite()) {
            return Err(EvalError::NonFinite {
                what: "probs",
                index: index * n_classes + c,
                value: f64::from(row[c]),
            });
        }
        if label >= n_classes {
            return Err(EvalError::LabelOutOfRange {
                what: "labels",
                index,
                label,
                n_classes,
            });
        }
        truth.push(label);
        predicted.push(argmax_unchecked(row));
    }
    confusion_from_predictions(&truth, &predicted, n_classes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_truth_by_prediction() {
        let probs = [
            [0.8f32, 0.1, 0.1],
            [0.1, 0.8, 0.1],
            [0.1, 0.8, 0.1],
            [0.3, 0.3, 0.4],
            [0.5, 0.5, 0.0], // tie → class 0
        ];
        let labels = [0, 1, 2, 2, 1];
        let m = confusion_matrix_rows(&probs, &labels).expect("valid");
        assert_eq!(m.counts, vec![vec![1, 0, 0], vec![1, 1, 0], vec![0, 1, 1]]);
        assert_eq!(m.total(), 5);
        assert_eq!(m.accuracy(), Some(0.6));
        let n = m.row_normalized();
        assert_eq!(n[0], vec![1.0, 0.0, 0.0]);
        assert_eq!(n[1], vec![0.5, 0.5, 0.0]);
    }

    #[test]
    fn empty_class_row_normalises_to_zeros() {
        let m = confusion_from_predictions(&[0, 0, 2], &[0, 2, 2], 3).expect("valid");
        let n = m.row_normalized();
        assert_eq!(n[1], vec![0.0, 0.0, 0.0]);
        assert_eq!(n[0], vec![0.5, 0.0, 0.5]);
        let empty = confusion_from_predictions(&[], &[], 2).expect("valid");
        assert_eq!(empty.accuracy(), None);
    }

    #[test]
    fn masked_skips_unlabelled_rows() {
        let probs = [0.9f32, 0.1, f32::NAN, 0.0, 0.2, 0.8];
        let m = confusion_matrix_masked(&probs, 2, &[Some(0), None, Some(0)]).expect("valid");
        assert_eq!(m.counts, vec![vec![1, 1], vec![0, 0]]);
    }

    #[test]
    fn rejects_bad_input() {
        assert!(matches!(
            confusion_from_predictions(&[0, 3], &[0, 1], 3),
            Err(EvalError::LabelOutOfRange {
                what: "truth",
                index: 1,
                ..
            })
        ));
        assert!(matches!(
            confusion_from_predictions(&[0, 1], &[0, 5], 3),
            Err(EvalError::LabelOutOfRange {
                what: "predicted",
                ..
            })
        ));
        assert!(matches!(
            confusion_from_predictions(&[0], &[], 3),
            Err(EvalError::LengthMismatch { .. })
        ));
        assert!(matches!(
            confusion_matrix(&[0.1, 0.2, 0.3], 2, &[0]),
            Err(EvalError::RaggedRows { .. })
        ));
        assert!(matches!(
            confusion_matrix(&[0.1, f32::NAN], 2, &[0]),
            Err(EvalError::NonFinite { index: 1, .. })
        ));
        assert!(matches!(
            confusion_matrix(&[0.1, 0.2], 2, &[0, 1]),
            Err(EvalError::LengthMismatch { .. })
        ));
        assert!(matches!(
            confusion_matrix_masked(&[0.1, 0.2], 2, &[Some(2)]),
            Err(EvalError::LabelOutOfRange { .. })
        ));
    }
}
