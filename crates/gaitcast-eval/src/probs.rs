//! Row helpers for class-score matrices: softmax and argmax.
//!
//! A score matrix is a flat, row-major `&[f32]` of `n_rows × n_classes` values (one row per
//! sample, one column per class, in the class order of the model's output). Arrays of rows
//! (`&[[f32; K]]`) convert to it for free with `as_flattened()`.
//!
//! Every value must be finite: a NaN in a model's output is a bug upstream, and silently ranking
//! it (NaN compares false with everything) would give a plausible-looking wrong metric.
//! Ties in [`argmax`] go to the lowest class index, as `numpy.argmax` does.

use crate::error::{EvalError, Result};

/// Checks a flat score matrix and returns its number of rows.
///
/// Errors when `n_classes` is zero, the length is not a multiple of it, or a value is not finite.
pub(crate) fn check_matrix(what: &'static str, data: &[f32], n_classes: usize) -> Result<usize> {
    if n_classes == 0 {
        return Err(EvalError::TooFewClasses {
            what,
            n_classes,
            min: 1,
        });
    }
    if !data.len().is_multiple_of(n_classes) {
        return Err(EvalError::RaggedRows {
            what,
            len: data.len(),
            n_classes,
        });
    }
    check_finite_f32(what, data)?;
    Ok(data.len() / n_classes)
}

/// Errors on the first value that is NaN or infinite.
pub(crate) fn check_finite_f32(what: &'static str, data: &[f32]) -> Result<()> {
    match data.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(EvalError::NonFinite {
            what,
            index,
            value: f64::from(data[index]),
        }),
        None => Ok(()),
    }
}

/// Errors on the first value that is NaN or infinite.
pub(crate) fn check_finite_f64(what: &'static str, data: &[f64]) -> Result<()> {
    match data.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(EvalError::NonFinite {
            what,
            index,
            value: data[index],
        }),
        None => Ok(()),
    }
}

/// Softmax of one row of logits, computed in f64 after subtracting the row maximum (so large
/// logits cannot overflow) and rounded to f32 at the end.
///
/// Errors on an empty row or a non-finite logit.
pub fn softmax(logits: &[f32]) -> Result<Vec<f32>> {
    if logits.is_empty() {
        return Err(EvalError::Empty { what: "logits" });
    }
    check_finite_f32("logits", logits)?;
    Ok(softmax_unchecked(logits))
}

fn softmax_unchecked(logits: &[f32]) -> Vec<f32> {
    let max = logits
        .iter()
        .fold(f64::NEG_INFINITY, |m, &v| m.max(f64::from(v)));
    let exps: Vec<f64> = logits.iter().map(|&v| (f64::from(v) - max).exp()).collect();
    // The maximum contributes exp(0) = 1, so the sum is at least 1: no division by zero.
    let sum: f64 = exps.iter().sum();
    exps.iter().map(|&e| (e / sum) as f32).collect()
}

/// Softmax over each row of a flat `n_rows × n_classes` logit matrix; same layout out.
///
/// Errors when `n_classes` is zero, the length is not a multiple of it, or a logit is not finite.
/// An empty matrix gives an empty result.
pub fn softmax_rows(logits: &[f32], n_classes: usize) -> Result<Vec<f32>> {
    check_matrix("logits", logits, n_classes)?;
    Ok(logits
        .chunks_exact(n_classes)
        .flat_map(softmax_unchecked)
        .collect())
}

/// Index of the largest value of a row; ties go to the lowest index (as `numpy.argmax`).
///
/// Errors on an empty row or a non-finite value.
pub fn argmax(row: &[f32]) -> Result<usize> {
    if row.is_empty() {
        return Err(EvalError::Empty { what: "row" });
    }
    check_finite_f32("row", row)?;
    Ok(argmax_unchecked(row))
}

pub(crate) fn argmax_unchecked(row: &[f32]) -> usize {
    let mut best = 0;
    for (i, &v) in row.iter().enumerate().skip(1) {
        // Strictly greater: an equal later value does not displace the first maximum.
        if v > row[best] {
            best = i;
        }
    }
    best
}

/// Argmax of each row of a flat `n_rows × n_classes` matrix.
///
/// Errors when `n_classes` is zero, the length is not a multiple of it, or a value is not finite.
pub fn argmax_rows(probs: &[f32], n_classes: usize) -> Result<Vec<usize>> {
    check_matrix("probs", probs, n_classes)?;
    Ok(probs
        .chunks_exact(n_classes)
        .map(argmax_unchecked)
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn softmax_sums_to_one_and_keeps_order() {
        let p = softmax(&[1.0, 2.0, 3.0]).expect("finite logits");
        let sum: f64 = p.iter().map(|&v| f64::from(v)).sum();
        assert!(close(sum, 1.0, 1e-6));
        assert!(p[0] < p[1] && p[1] < p[2]);
        // exp(1) / (exp(1) + exp(2) + exp(3))
        assert!(close(f64::from(p[0]), 0.090_030_573_170_380_46, 1e-7));
    }

    #[test]
    fn softmax_is_shift_invariant_and_survives_large_logits() {
        let a = softmax(&[1000.0, 1001.0, 1002.0]).expect("finite logits");
        let b = softmax(&[0.0, 1.0, 2.0]).expect("finite logits");
        for (x, y) in a.iter().zip(&b) {
            assert!(close(f64::from(*x), f64::from(*y), 1e-7));
        }
    }

    #[test]
    fn softmax_rows_handles_each_row() {
        let p = softmax_rows(&[0.0, 0.0, 5.0, -5.0], 2).expect("valid matrix");
        assert_eq!(p.len(), 4);
        assert!(close(f64::from(p[0]), 0.5, 1e-7));
        assert!(p[2] > 0.99);
        assert!(softmax_rows(&[], 3).expect("empty is fine").is_empty());
    }

    #[test]
    fn softmax_rejects_bad_input() {
        assert!(matches!(softmax(&[]), Err(EvalError::Empty { .. })));
        assert!(matches!(
            softmax(&[0.0, f32::NAN]),
            Err(EvalError::NonFinite { index: 1, .. })
        ));
        assert!(matches!(
            softmax_rows(&[0.0; 5], 2),
            Err(EvalError::RaggedRows { len: 5, .. })
        ));
        assert!(matches!(
            softmax_rows(&[0.0; 4], 0),
            Err(EvalError::TooFewClasses { .. })
        ));
    }

    #[test]
    fn argmax_takes_first_of_ties() {
        assert_eq!(argmax(&[0.2, 0.5, 0.5]).expect("finite"), 1);
        assert_eq!(argmax(&[0.7, 0.2, 0.1]).expect("finite"), 0);
        assert_eq!(argmax(&[-1.0]).expect("finite"), 0);
        assert_eq!(
            argmax_rows(&[0.1, 0.9, 0.6, 0.4, 0.5, 0.5], 2).expect("valid"),
            vec![1, 0, 0]
        );
        assert!(matches!(argmax(&[]), Err(EvalError::Empty { .. })));
        assert!(matches!(
            argmax(&[f32::INFINITY]),
            Err(EvalError::NonFinite { .. })
        ));
    }
}
