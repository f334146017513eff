//! Area under the ROC curve: binary, and one-vs-rest macro over classes.
//!
//! # Binary AUROC
//!
//! [`binary_auroc`] follows scikit-learn's `roc_auc_score`: the ROC curve has one point per
//! *distinct* score, so tied scores move the curve diagonally and the trapezoidal area counts a
//! tied positive–negative pair as half a correct ordering. That area equals the Mann–Whitney
//! statistic U / (n_pos · n_neg), which is how it is computed here: sort once, walk the groups of
//! equal scores, and accumulate an exact integer numerator (2 · correct + tied pairs) before one
//! final division in f64. The result is 1 for a perfect ranking, 0 for a reversed one and 0.5 when
//! every score is tied.
//!
//! # One-vs-rest macro AUROC
//!
//! [`ovr_macro_auroc`] (flat matrix), [`ovr_macro_auroc_rows`] (`&[[f32; K]]`) and
//! [`ovr_macro_auroc_masked`] (labels `Option<usize>`, `None` = not scored) score class `c`'s
//! column against "label == c" for each class and average the per-class AUROCs with equal weight
//! (the paper's metric, Sec. V).
//!
//! **Undefined classes.** A class that no scored sample carries (or that every scored sample
//! carries) has no negatives or no positives, and its one-vs-rest AUROC is undefined. Such a class
//! is *skipped*: the macro average is taken over the classes that have both positives and
//! negatives, and [`OvrAuroc::classes_used`] lists them. If no class qualifies the result is
//! [`EvalError::NoScorableClass`]. This deliberately differs from scikit-learn, which gives no
//! number when a class is absent from `y_true`: `roc_auc_score(multi_class="ovr",
//! average="macro")` raises `ValueError` (fewer classes in `y_true` than score columns), and with
//! `labels=[0, 1, 2]` scikit-learn 1.9 returns NaN with an `UndefinedMetricWarning` (older
//! releases raised). A user who never climbs stairs in one fold should still get a score for the
//! modes they do use, and reports show `classes_used` next to the number. When every class is
//! present the result equals scikit-learn's.
//!
//! Also unlike scikit-learn, rows need not sum to one (the metric only ranks the scores, so logits
//! work as well as probabilities) and only the rows that are scored are checked for finiteness.

use serde::{Deserialize, Serialize};

use crate::error::{EvalError, Result};
use crate::probs::check_finite_f64;

/// One-vs-rest AUROC of a multi-class classifier.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OvrAuroc {
    /// Mean of the defined per-class AUROCs (equal weight per class in `classes_used`).
    pub macro_auroc: f64,
    /// AUROC of each class against the rest; `None` where the class lacks positives or negatives.
    pub per_class: Vec<Option<f64>>,
    /// The classes averaged into `macro_auroc`, ascending.
    pub classes_used: Vec<usize>,
    /// Number of samples scored (rows with a label).
    pub n_scored: usize,
}

/// Binary AUROC with scikit-learn's tie semantics (see the module docs).
///
/// `scores[i]` is the score of sample `i` (higher = more positive), `is_positive[i]` its truth.
/// Accepts `f32` or `f64` scores; the computation is in f64.
///
/// Errors when the slices differ in length, are empty, hold a non-finite score, or when the
/// samples are all positive or all negative (the AUROC is undefined then).
pub fn binary_auroc<S: Copy + Into<f64>>(scores: &[S], is_positive: &[bool]) -> Result<f64> {
    if scores.len() != is_positive.len() {
        return Err(EvalError::LengthMismatch {
            what: "is_positive",
            expected: scores.len(),
            found: is_positive.len(),
        });
    }
    if scores.is_empty() {
        return Err(EvalError::Empty { what: "scores" });
    }
    let pairs: Vec<(f64, bool)> = scores
        .iter()
        .zip(is_positive)
        .map(|(&s, &p)| (s.into(), p))
        .collect();
    let values: Vec<f64> = pairs.iter().map(|&(s, _)| s).collect();
    check_finite_f64("scores", &values)?;
    auroc_of_pairs("scores", pairs)
}

/// AUROC of finite `(score, positive)` pairs; errors when one class is missing.
fn auroc_of_pairs(what: &'static str, mut pairs: Vec<(f64, bool)>) -> Result<f64> {
    let positives = pairs.iter().filter(|&&(_, p)| p).count();
    let negatives = pairs.len() - positives;
    if positives == 0 || negatives == 0 {
        return Err(EvalError::SingleClass {
            what,
            positives,
            negatives,
        });
    }
    // Scores are finite here, so partial_cmp never fails; -0.0 and 0.0 compare equal and end up
    // in one tie group, as in scikit-learn.
    pairs.sort_by(|a, b| a.0.partial_cmp(&b.0).unwrap_or(std::cmp::Ordering::Equal));

    // numerator = 2 · #(pos ranked above neg) + #(pos tied with neg), exact in integers.
    let mut numerator: u128 = 0;
    let mut negatives_below: u128 = 0;
    let mut start = 0;
    while start < pairs.len() {
        let value = pairs[start].0;
        let mut end = start;
        let (mut group_pos, mut group_neg) = (0u128, 0u128);
        while end < pairs.len() && pairs[end].0 == value {
            if pairs[end].1 {
                group_pos += 1;
            } else {
                group_neg += 1;
            }
            end += 1;
        }
        numerator += 2 * group_pos * negatives_below + group_pos * group_neg;
        negatives_below += group_neg;
        start = end;
    }
    let denominator = 2.0 * positives as f64 * negatives as f64;
    Ok(numerator as f64 / denominator)
}

/// One-vs-rest macro AUROC from a flat row-major `n_samples × n_classes` score matrix.
///
/// `labels[i]` is the true class of row `i`. Classes without both positives and negatives are
/// skipped (see the module docs). Errors when `n_classes < 2`, the matrix is ragged or does not
/// have one row per label, a label is `>= n_classes`, a score is not finite, the input is empty,
/// or no class is scorable.
pub fn ovr_macro_auroc(probs: &[f32], n_classes: usize, labels: &[usize]) -> Result<OvrAuroc> {
    ovr_core(
        probs,
        n_classes,
        labels.iter().map(|&l| Some(l)),
        labels.len(),
    )
}

/// [`ovr_macro_auroc`] over an array of rows, e.g. `&[[f32; 3]]`.
pub fn ovr_macro_auroc_rows<const K: usize>(
    probs: &[[f32; K]],
    labels: &[usize],
) -> Result<OvrAuroc> {
    ovr_macro_auroc(probs.as_flattened(), K, labels)
}

/// [`ovr_macro_auroc`] with optional labels: rows whose label is `None` (excluded samples, or
/// target-window positions outside the sequence) are not scored, and their scores are not checked.
pub fn ovr_macro_auroc_masked(
    probs: &[f32],
    n_classes: usize,
    labels: &[Option<usize>],
) -> Result<OvrAuroc> {
    ovr_core(probs, n_classes, labels.iter().copied(), labels.len())
}

fn ovr_core(
    probs: &[f32],
    n_classes: usize,
    labels: impl Iterator<Item = Option<usize>>,
    n_labels: usize,
) -> Result<OvrAuroc> {
    if n_classes < 2 {
        return Err(EvalError::TooFewClasses {
            what: "probs",
            n_classes,
            min: 2,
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
    if n_rows != n_labels {
        return Err(EvalError::LengthMismatch {
            what: "labels",
            expected: n_rows,
            found: n_labels,
        });
    }
    if n_rows == 0 {
        return Err(EvalError::Empty { what: "probs" });
    }

    // Gather the scored rows once, validating labels and scores.
    let mut rows: Vec<(&[f32], usize)> = Vec::with_capacity(n_rows);
    for (index, (row, label)) in probs.chunks_exact(n_classes).zip(labels).enumerate() {
        let Some(label) = label else { continue };
        if label >= n_classes {
            return Err(EvalError::LabelOutOfRange {
                what: "labels",
                index,
                label,
                n_classes,
            });
        }
        if let Some(c) = row.iter().position(|v| !v.is_finite()) {
            return Err(EvalError::NonFinite {
                what: "probs",
                index: index * n_classes + c,
                value: f64::from(row[c]),
            });
        }
        rows.push((row, label));
    }
    let n_scored = rows.len();

    let mut counts = vec![0usize; n_classes];
    for &(_, label) in &rows {
        counts[label] += 1;
    }
    let mut per_class = vec![None; n_classes];
    let mut classes_used = Vec::new();
    for class in 0..n_classes {
        if counts[class] == 0 || counts[class] == n_scored {
            continue;
        }
        let pairs = rows
            .iter()
            .map(|&(row, label)| (f64::from(row[class]), label == class))
            .collect();
        per_class[class] = Some(auroc_of_pairs("probs", pairs)?);
        classes_used.push(class);
    }
    if classes_used.is_empty() {
        return Err(EvalError::NoScorableClass {
            what: "labels",
            n_scored,
        });
    }
    let sum: f64 = per_class.iter().flatten().sum();
    Ok(OvrAuroc {
        macro_auroc: sum / classes_used.len() as f64,
        per_class,
        classes_used,
        n_scored,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn perfect_classifier_scores_one() {
        let scores = [0.1f32, 0.2, 0.3, 0.8, 0.9];
        let truth = [false, false, false, true, true];
        assert_eq!(binary_auroc(&scores, &truth).expect("defined"), 1.0);
    }

    #[test]
    fn reversed_classifier_scores_zero() {
        let scores = [0.9f64, 0.8, 0.3, 0.2, 0.1];
        let truth = [false, false, false, true, true];
        assert_eq!(binary_auroc(&scores, &truth).expect("defined"), 0.0);
    }

    #[test]
    fn all_tied_scores_give_one_half() {
        let scores = [0.5f32; 6];
        let truth = [true, false, true, false, false, true];
        assert_eq!(binary_auroc(&scores, &truth).expect("defined"), 0.5);
    }

    #[test]
    fn ties_count_half() {
        // Pairs (pos, neg): (0.5, 0.1) correct, (0.5, 0.5) tie, (0.9, 0.1) correct,
        // (0.9, 0.5) correct → (3 + 0.5) / 4.
        let scores = [0.1f32, 0.5, 0.5, 0.9];
        let truth = [false, false, true, true];
        assert!(close(
            binary_auroc(&scores, &truth).expect("defined"),
            0.875,
            1e-15
        ));
    }

    #[test]
    fn negative_zero_ties_with_zero() {
        let scores = [-0.0f64, 0.0];
        assert_eq!(binary_auroc(&scores, &[true, false]).expect("defined"), 0.5);
    }

    #[test]
    fn random_scores_are_near_one_half() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let scores: Vec<f32> = (0..20_000).map(|_| rng.random::<f32>()).collect();
        let truth: Vec<bool> = (0..20_000).map(|_| rng.random::<bool>()).collect();
        let auc = binary_auroc(&scores, &truth).expect("defined");
        assert!(close(auc, 0.5, 0.02), "auc = {auc}");
    }

    #[test]
    fn binary_rejects_bad_input() {
        assert!(matches!(
            binary_auroc::<f32>(&[], &[]),
            Err(EvalError::Empty { .. })
        ));
        assert!(matches!(
            binary_auroc(&[0.1f32], &[true, false]),
            Err(EvalError::LengthMismatch { .. })
        ));
        assert!(matches!(
            binary_auroc(&[0.1f32, 0.2], &[true, true]),
            Err(EvalError::SingleClass {
                positives: 2,
                negatives: 0,
                ..
            })
        ));
        assert!(matches!(
            binary_auroc(&[0.1f32, f32::NAN], &[true, false]),
            Err(EvalError::NonFinite { index: 1, .. })
        ));
    }

    #[test]
    fn ovr_perfect_and_reversed() {
        let probs = [
            [0.8f32, 0.1, 0.1],
            [0.1, 0.8, 0.1],
            [0.1, 0.1, 0.8],
            [0.7, 0.2, 0.1],
        ];
        let labels = [0, 1, 2, 0];
        let r = ovr_macro_auroc_rows(&probs, &labels).expect("defined");
        assert_eq!(r.macro_auroc, 1.0);
        assert_eq!(r.classes_used, vec![0, 1, 2]);
        assert_eq!(r.n_scored, 4);

        let reversed: Vec<[f32; 3]> = probs.iter().map(|r| r.map(|v| 1.0 - v)).collect();
        let r = ovr_macro_auroc_rows(&reversed, &labels).expect("defined");
        assert_eq!(r.macro_auroc, 0.0);
    }

    #[test]
    fn ovr_is_mean_of_binary_aurocs() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let n = 200;
        let probs: Vec<f32> = (0..n * 3).map(|_| rng.random::<f32>()).collect();
        let labels: Vec<usize> = (0..n).map(|_| rng.random_range(0..3)).collect();
        let r = ovr_macro_auroc(&probs, 3, &labels).expect("defined");
        let mut sum = 0.0;
        for c in 0..3 {
            let col: Vec<f32> = probs.chunks_exact(3).map(|row| row[c]).collect();
            let truth: Vec<bool> = labels.iter().map(|&l| l == c).collect();
            let b = binary_auroc(&col, &truth).expect("defined");
            assert_eq!(r.per_class[c], Some(b));
            sum += b;
        }
        assert!(close(r.macro_auroc, sum / 3.0, 1e-15));
    }

    #[test]
    fn ovr_skips_an_absent_class() {
        let probs = [
            [0.8f32, 0.1, 0.1],
            [0.2, 0.1, 0.7],
            [0.6, 0.3, 0.1],
            [0.3, 0.3, 0.4],
        ];
        let labels = [0, 2, 0, 2];
        let r = ovr_macro_auroc_rows(&probs, &labels).expect("defined");
        assert_eq!(r.classes_used, vec![0, 2]);
        assert_eq!(r.per_class[1], None);
        assert_eq!(r.macro_auroc, 1.0);
    }

    #[test]
    fn ovr_errors_when_no_class_is_scorable() {
        let probs = [[0.8f32, 0.1, 0.1], [0.2, 0.1, 0.7]];
        assert!(matches!(
            ovr_macro_auroc_rows(&probs, &[1, 1]),
            Err(EvalError::NoScorableClass { n_scored: 2, .. })
        ));
        // Every label masked out: nothing scored.
        assert!(matches!(
            ovr_macro_auroc_masked(probs.as_flattened(), 3, &[None, None]),
            Err(EvalError::NoScorableClass { n_scored: 0, .. })
        ));
    }

    #[test]
    fn masked_rows_are_ignored_even_if_not_finite() {
        let probs = [0.9f32, 0.1, f32::NAN, f32::NAN, 0.2, 0.8];
        let r = ovr_macro_auroc_masked(&probs, 2, &[Some(0), None, Some(1)]).expect("defined");
        assert_eq!(r.macro_auroc, 1.0);
        assert_eq!(r.n_scored, 2);
    }

    #[test]
    fn ovr_rejects_bad_input() {
        assert!(matches!(
            ovr_macro_auroc(&[0.1, 0.9], 1, &[0, 0]),
            Err(EvalError::TooFewClasses { .. })
        ));
        assert!(matches!(
            ovr_macro_auroc(&[0.1, 0.9, 0.3], 2, &[0]),
            Err(EvalError::RaggedRows { .. })
        ));
        assert!(matches!(
            ovr_macro_auroc(&[0.1, 0.9], 2, &[0, 1]),
            Err(EvalError::LengthMismatch { .. })
        ));
        assert!(matches!(
            ovr_macro_auroc(&[0.1, 0.9, 0.5, 0.5], 2, &[0, 2]),
            Err(EvalError::LabelOutOfRange {
                index: 1,
                label: 2,
                ..
            })
        ));
        assert!(matches!(
            ovr_macro_auroc(&[], 3, &[]),
            Err(EvalError::Empty { .. })
        ));
        assert!(matches!(
            ovr_macro_auroc(&[0.1, f32::INFINITY, 0.5, 0.5], 2, &[0, 1]),
            Err(EvalError::NonFinite { index: 1, .. })
        ));
    }
}
