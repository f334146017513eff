//! AUROC along the target window, the repeat-the-current-estimate baseline, and δ.
//!
//! At each step `k` the model estimates the class of every step `k + j` for the offsets `j` of
//! the target window (−N..=N in the paper). The estimate for offset `j` made at step `k` is scored
//! against `label[k + j]`; where `k + j` falls outside the sequence, or the label there is
//! excluded, that estimate is not scored (`None`).
//!
//! - [`offset_labels`] builds the labels of one offset from the labels of a sequence;
//! - [`per_offset_auroc`] scores caller-aligned per-offset arrays, and [`target_window_auroc`]
//!   scores a whole `n_steps × n_offsets × n_classes` output block of one sequence;
//! - [`repeat_current_auroc`] is the baseline of Fig. 5: for `j > 0` the estimate for step `k + j`
//!   is the model's offset-0 estimate made at step `k`, i.e. the offset-0 row of step `k` is scored
//!   against `label[k + j]`. At `j = 0` it is the offset-0 curve itself;
//! - [`mean_curve`] averages per-user curves and [`select_delta`] picks δ, the offset with the
//!   best mean AUROC.
//!
//! **Undefined points.** An offset whose scored samples give no class with both positives and
//! negatives has no AUROC; curves carry `None` there instead of failing, because short sequences
//! legitimately leave the far ends of the window unscored. Malformed input (ragged matrices, labels
//! out of range, non-finite scores) is still an error, wrapped in [`EvalError::AtOffset`].
//!
//! **Mean over users is strict.** [`mean_curve`] gives `None` at an offset where any user's curve
//! is undefined: a mean over a different subset of users at each offset would compare unlike with
//! unlike when choosing δ.
//!
//! **Ties in δ.** When several offsets share the best mean AUROC (exact f64 equality), δ is the one
//! closest to 0, the least extrapolated estimate; between `−j` and `+j` the past offset `−j` wins,
//! because its label is already observed at step `k`.

use serde::{Deserialize, Serialize};

use crate::auroc::{OvrAuroc, ovr_macro_auroc_masked};
use crate::error::{EvalError, Result};

/// Labels of one target-window offset: element `k` is `labels[k + offset]`, or `None` where
/// `k + offset` is outside the sequence.
pub fn offset_labels(labels: &[Option<usize>], offset: i32) -> Vec<Option<usize>> {
    let n = labels.len() as i64;
    (0..n)
        .map(|k| {
            let t = k + i64::from(offset);
            if (0..n).contains(&t) {
                labels[t as usize]
            } else {
                None
            }
        })
        .collect()
}

/// Scores one offset, mapping "no scorable class" to `None` and wrapping other errors.
fn score_offset(
    position: usize,
    probs: &[f32],
    n_classes: usize,
    labels: &[Option<usize>],
) -> Result<Option<OvrAuroc>> {
    match ovr_macro_auroc_masked(probs, n_classes, labels) {
        Ok(r) => Ok(Some(r)),
        Err(EvalError::NoScorableClass { .. }) => Ok(None),
        // An offset with no rows at all (an empty sequence) is also just undefined.
        Err(EvalError::Empty { .. }) => Ok(None),
        Err(e) => Err(EvalError::AtOffset {
            position,
            source: Box::new(e),
        }),
    }
}

/// One-vs-rest macro AUROC of each offset from caller-aligned arrays.
///
/// `probs[o]` is the flat `n_samples × n_classes` score matrix of offset `o` and `labels[o]` the
/// matching labels (`None` = not scored), e.g. from [`offset_labels`]. The result has one entry per
/// offset, `None` where the AUROC is undefined (see the module docs).
///
/// Errors when `probs` and `labels` have different lengths, or when the data of an offset is
/// malformed ([`EvalError::AtOffset`] names its position).
pub fn per_offset_auroc<P, L>(
    probs: &[P],
    labels: &[L],
    n_classes: usize,
) -> Result<Vec<Option<OvrAuroc>>>
where
    P: AsRef<[f32]>,
    L: AsRef<[Option<usize>]>,
{
    if probs.len() != labels.len() {
        return Err(EvalError::LengthMismatch {
            what: "labels (one array per offset)",
            expected: probs.len(),
            found: labels.len(),
        });
    }
    probs
        .iter()
        .zip(labels)
        .enumerate()
        .map(|(o, (p, l))| score_offset(o, p.as_ref(), n_classes, l.as_ref()))
        .collect()
}

/// One-vs-rest macro AUROC of each offset of one sequence's target-window output.
///
/// `probs` is row-major `n_steps × offsets.len() × n_classes` (the model's output block at every
/// step), `labels` the sequence's labels (`n_steps` of them, `None` = excluded). The estimate for
/// `offsets[o]` made at step `k` is scored against `labels[k + offsets[o]]`.
///
/// Errors when `n_classes < 2`, `offsets` is empty, `probs` does not have
/// `labels.len() × offsets.len() × n_classes` values, or an offset's data is malformed.
pub fn target_window_auroc(
    probs: &[f32],
    offsets: &[i32],
    n_classes: usize,
    labels: &[Option<usize>],
) -> Result<Vec<Option<OvrAuroc>>> {
    if n_classes < 2 {
        return Err(EvalError::TooFewClasses {
            what: "probs",
            n_classes,
            min: 2,
        });
    }
    if offsets.is_empty() {
        return Err(EvalError::Empty { what: "offsets" });
    }
    let expected = labels
        .len()
        .checked_mul(offsets.len())
        .and_then(|v| v.checked_mul(n_classes))
        .ok_or_else(|| EvalError::InvalidArgument {
            what: "probs",
            message: "n_steps × n_offsets × n_classes overflows usize".to_owned(),
        })?;
    if probs.len() != expected {
        return Err(EvalError::LengthMismatch {
            what: "probs (n_steps × n_offsets × n_classes)",
            expected,
            found: probs.len(),
        });
    }
    let step_len = offsets.len() * n_classes;
    offsets
        .iter()
        .enumerate()
        .map(|(o, &offset)| {
            let column: Vec<f32> = probs
                .chunks_exact(step_len)
                .flat_map(|step| &step[o * n_classes..(o + 1) * n_classes])
                .copied()
                .collect();
            score_offset(o, &column, n_classes, &offset_labels(labels, offset))
        })
        .collect()
}

/// AUROC curve of the repeat-the-current-estimate baseline, for offsets `j = 0..=max_offset`.
///
/// `probs_now` is the flat `n_steps × n_classes` matrix of the model's offset-0 estimates (row
/// `k` = the estimate for step `k` made at step `k`), `labels` the sequence's labels. Entry `j`
/// scores row `k` against `labels[k + j]`, i.e. the current estimate repeated `j` steps into the
/// future; steps with `k + j` past the end are not scored. Entry 0 equals the offset-0 point of
/// [`target_window_auroc`].
///
/// Errors when `probs_now` is ragged or does not have one row per label, or its data is malformed.
pub fn repeat_current_auroc(
    probs_now: &[f32],
    n_classes: usize,
    labels: &[Option<usize>],
    max_offset: usize,
) -> Result<Vec<Option<OvrAuroc>>> {
    let max = i32::try_from(max_offset).map_err(|_| EvalError::InvalidArgument {
        what: "max_offset",
        message: format!("{max_offset} does not fit an i32 offset"),
    })?;
    (0..=max)
        .map(|j| score_offset(j as usize, probs_now, n_classes, &offset_labels(labels, j)))
        .collect()
}

/// The macro AUROC of each point of a curve (`None` stays `None`).
pub fn macro_curve(curve: &[Option<OvrAuroc>]) -> Vec<Option<f64>> {
    curve
        .iter()
        .map(|p| p.as_ref().map(|r| r.macro_auroc))
        .collect()
}

/// Mean of several curves (e.g. one per user), point by point.
///
/// A point is `None` unless every curve is defined there (strict, see the module docs). Errors
/// when there are no curves, when the curves differ in length, or when a value is not finite.
pub fn mean_curve<C: AsRef<[Option<f64>]>>(curves: &[C]) -> Result<Vec<Option<f64>>> {
    let first = curves.first().ok_or(EvalError::Empty { what: "curves" })?;
    let len = first.as_ref().len();
    for c in curves {
        let c = c.as_ref();
        if c.len() != len {
            return Err(EvalError::LengthMismatch {
                what: "curves",
                expected: len,
                found: c.len(),
            });
        }
        if let Some(index) = c.iter().position(|v| v.is_some_and(|v| !v.is_finite())) {
            return Err(EvalError::NonFinite {
                what: "curves",
                index,
                value: c[index].unwrap_or(f64::NAN),
            });
        }
    }
    Ok((0..len)
        .map(|i| {
            let mut sum = 0.0;
            for c in curves {
                sum += c.as_ref()[i]?;
            }
            Some(sum / curves.len() as f64)
        })
        .collect())
}

/// The chosen target-window offset δ and its mean AUROC.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Delta {
    /// The offset δ.
    pub offset: i32,
    /// Its index in the caller's offsets.
    pub index: usize,
    /// The mean AUROC at δ.
    pub auroc: f64,
}

/// δ: the offset with the highest (mean) AUROC; ties go to the offset closest to 0, and between
/// `−j` and `+j` to `−j` (see the module docs).
///
/// `offsets[i]` labels `auroc[i]`; undefined points (`None`) are not candidates. Errors when the
/// slices differ in length or are empty, an offset repeats, a value is not finite, or no point is
/// defined.
pub fn select_delta(offsets: &[i32], auroc: &[Option<f64>]) -> Result<Delta> {
    if offsets.len() != auroc.len() {
        return Err(EvalError::LengthMismatch {
            what: "auroc (one value per offset)",
            expected: offsets.len(),
            found: auroc.len(),
        });
    }
    if offsets.is_empty() {
        return Err(EvalError::Empty { what: "offsets" });
    }
    let mut sorted = offsets.to_vec();
    sorted.sort_unstable();
    if let Some(w) = sorted.windows(2).find(|w| w[0] == w[1]) {
        return Err(EvalError::InvalidArgument {
            what: "offsets",
            message: format!("offset {} appears more than once", w[0]),
        });
    }
    let mut best: Option<Delta> = None;
    for (index, (&offset, value)) in offsets.iter().zip(auroc).enumerate() {
        let Some(value) = *value else { continue };
        if !value.is_finite() {
            return Err(EvalError::NonFinite {
                what: "auroc",
                index,
                value,
            });
        }
        let candidate = Delta {
            offset,
            index,
            auroc: value,
        };
        best = Some(match best {
            None => candidate,
            Some(b) if better(&candidate, &b) => candidate,
            Some(b) => b,
        });
    }
    best.ok_or(EvalError::NoEligibleOffset {
        what: "auroc",
        n_curves: 1,
    })
}

/// Whether `a` beats `b`: higher AUROC, then smaller |offset|, then the negative offset.
fn better(a: &Delta, b: &Delta) -> bool {
    if a.auroc != b.auroc {
        return a.auroc > b.auroc;
    }
    let (da, db) = (i64::from(a.offset).abs(), i64::from(b.offset).abs());
    if da != db {
        return da < db;
    }
    a.offset < b.offset
}

/// δ from per-user curves: [`mean_curve`] (strict) then [`select_delta`].
///
/// Errors as those two do; [`EvalError::NoEligibleOffset`] when no offset is defined for every
/// curve.
pub fn delta_from_curves<C: AsRef<[Option<f64>]>>(offsets: &[i32], curves: &[C]) -> Result<Delta> {
    let mean = mean_curve(curves)?;
    select_delta(offsets, &mean).map_err(|e| match e {
        EvalError::NoEligibleOffset { what, .. } => EvalError::NoEligibleOffset {
            what,
            n_curves: curves.len(),
        },
        e => e,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A sequence of 3 classes in blocks, with one excluded sample.
    fn labels() -> Vec<Option<usize>> {
        let mut l: Vec<Option<usize>> = (0..90).map(|k| Some(k / 30)).collect();
        l[45] = None;
        l
    }

    /// Noisy one-hot-ish scores for the label at `k + offset`.
    fn block(labels: &[Option<usize>], offsets: &[i32], seed: u64) -> Vec<f32> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut out = Vec::new();
        for k in 0..labels.len() {
            for &o in offsets {
                let t = (k as i64 + i64::from(o)).clamp(0, labels.len() as i64 - 1) as usize;
                let truth = labels[t].unwrap_or(1);
                for c in 0..3 {
                    let signal = if c == truth { 0.4 } else { 0.0 };
                    out.push(signal + rng.random::<f32>() * (0.5 + 0.05 * o.abs() as f32));
                }
            }
        }
        out
    }

    #[test]
    fn offset_labels_shift_and_pad() {
        let l = [Some(0), Some(1), None, Some(2)];
        assert_eq!(offset_labels(&l, 0), l.to_vec());
        assert_eq!(offset_labels(&l, 1), vec![Some(1), None, Some(2), None]);
        assert_eq!(offset_labels(&l, -2), vec![None, None, Some(0), Some(1)]);
        assert_eq!(offset_labels(&l, 10), vec![None; 4]);
        assert_eq!(offset_labels(&[], 3), Vec::<Option<usize>>::new());
    }

    #[test]
    fn target_window_matches_per_offset() {
        let labels = labels();
        let offsets = [-3, 0, 2];
        let probs = block(&labels, &offsets, 1);
        let tw = target_window_auroc(&probs, &offsets, 3, &labels).expect("valid");
        let per: Vec<Vec<f32>> = (0..offsets.len())
            .map(|o| {
                probs
                    .chunks_exact(9)
                    .flat_map(|s| s[o * 3..o * 3 + 3].to_vec())
                    .collect()
            })
            .collect();
        let lab: Vec<Vec<Option<usize>>> =
            offsets.iter().map(|&o| offset_labels(&labels, o)).collect();
        let po = per_offset_auroc(&per, &lab, 3).expect("valid");
        assert_eq!(tw, po);
        assert!(tw.iter().all(Option::is_some));
    }

    #[test]
    fn repeat_baseline_equals_offset_zero_curve_at_zero() {
        let labels = labels();
        let offsets = [-1, 0, 1];
        let probs = block(&labels, &offsets, 2);
        let tw = target_window_auroc(&probs, &offsets, 3, &labels).expect("valid");
        let now: Vec<f32> = probs
            .chunks_exact(9)
            .flat_map(|s| s[3..6].to_vec())
            .collect();
        let rep = repeat_current_auroc(&now, 3, &labels, 20).expect("valid");
        assert_eq!(rep.len(), 21);
        assert_eq!(rep[0], tw[1]);
        // Repeating the current estimate further ahead scores fewer samples and degrades.
        let r0 = rep[0].as_ref().expect("defined");
        let r20 = rep[20].as_ref().expect("defined");
        assert_eq!(r20.n_scored, 90 - 20 - 1);
        assert!(r20.macro_auroc < r0.macro_auroc);
    }

    #[test]
    fn repeat_baseline_compares_row_k_with_label_k_plus_j() {
        // Perfect current estimates; at j = 1 only the step before each change is wrong.
        let labels = [Some(0), Some(0), Some(1), Some(1)];
        let now = [1.0f32, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 1.0];
        let rep = repeat_current_auroc(&now, 2, &labels, 3).expect("valid");
        assert_eq!(rep[0].as_ref().expect("defined").macro_auroc, 1.0);
        // j = 1: rows 0..3 vs labels [0, 1, 1]; row 1 (says 0) is scored as class 1.
        let r1 = rep[1].as_ref().expect("defined");
        assert_eq!(r1.n_scored, 3);
        assert!(r1.macro_auroc < 1.0);
        // j = 3: one scored sample, single class: undefined.
        assert_eq!(rep[3], None);
    }

    #[test]
    fn edges_are_none_not_errors() {
        // Two steps × offsets [0, 5] × two classes; offset 5 points past the end everywhere.
        let labels = [Some(0), Some(1)];
        let probs = [0.9f32, 0.1, 0.1, 0.9, 0.2, 0.8, 0.1, 0.9];
        let r = target_window_auroc(&probs, &[0, 5], 2, &labels).expect("valid");
        assert!(r[0].is_some());
        assert_eq!(r[1], None);
    }

    #[test]
    fn malformed_offset_is_an_error_with_position() {
        let probs = vec![vec![0.9f32, 0.1, 0.1, 0.9], vec![0.9f32, 0.1, 0.1]];
        let labels = vec![vec![Some(0), Some(1)], vec![Some(0), Some(1)]];
        match per_offset_auroc(&probs, &labels, 2) {
            Err(EvalError::AtOffset { position, source }) => {
                assert_eq!(position, 1);
                assert!(matches!(*source, EvalError::RaggedRows { .. }));
            }
            other => panic!("expected AtOffset, got {other:?}"),
        }
        assert!(matches!(
            target_window_auroc(&[0.0; 7], &[0, 1], 2, &[Some(0), Some(1)]),
            Err(EvalError::LengthMismatch { expected: 8, .. })
        ));
        assert!(matches!(
            target_window_auroc(&[], &[], 2, &[]),
            Err(EvalError::Empty { .. })
        ));
    }

    #[test]
    fn mean_curve_is_strict() {
        let a = vec![Some(0.8), Some(0.9), None];
        let b = vec![Some(0.6), Some(0.7), Some(0.5)];
        let m = mean_curve(&[a, b]).expect("valid");
        assert_eq!(m.len(), 3);
        assert!((m[0].expect("defined") - 0.7).abs() < 1e-15);
        assert!((m[1].expect("defined") - 0.8).abs() < 1e-15);
        assert_eq!(m[2], None);
        assert!(matches!(
            mean_curve::<Vec<Option<f64>>>(&[]),
            Err(EvalError::Empty { .. })
        ));
        assert!(matches!(
            mean_curve(&[vec![Some(0.5)], vec![]]),
            Err(EvalError::LengthMismatch { .. })
        ));
        assert!(matches!(
            mean_curve(&[vec![Some(f64::NAN)]]),
            Err(EvalError::NonFinite { .. })
        ));
    }

    #[test]
    fn delta_picks_best_then_closest_to_zero_then_past() {
        let offsets = [-3, -2, -1, 0, 1, 2, 3];
        let d = select_delta(
            &offsets,
            &[
                Some(0.7),
                Some(0.9),
                Some(0.8),
                Some(0.6),
                None,
                Some(0.5),
                Some(0.4),
            ],
        )
        .expect("defined");
        assert_eq!((d.offset, d.index, d.auroc), (-2, 1, 0.9));

        let tie = [
            Some(0.9),
            Some(0.5),
            Some(0.9),
            Some(0.5),
            Some(0.9),
            Some(0.5),
            Some(0.9),
        ];
        assert_eq!(select_delta(&offsets, &tie).expect("defined").offset, -1);
        let sym = [Some(0.9), None, None, None, None, None, Some(0.9)];
        assert_eq!(select_delta(&offsets, &sym).expect("defined").offset, -3);
        let zero = [Some(0.9), None, None, Some(0.9), None, None, None];
        assert_eq!(select_delta(&offsets, &zero).expect("defined").offset, 0);
    }

    #[test]
    fn delta_errors() {
        assert!(matches!(
            select_delta(&[0, 1], &[None, None]),
            Err(EvalError::NoEligibleOffset { .. })
        ));
        assert!(matches!(
            select_delta(&[0, 0], &[Some(0.5), Some(0.6)]),
            Err(EvalError::InvalidArgument { .. })
        ));
        assert!(matches!(
            select_delta(&[0], &[]),
            Err(EvalError::LengthMismatch { .. })
        ));
        assert!(matches!(
            delta_from_curves(&[0, 1], &[vec![Some(0.5), None], vec![None, Some(0.6)]]),
            Err(EvalError::NoEligibleOffset { n_curves: 2, .. })
        ));
        // Means 0.5 and 0.5 (exact in binary): the tie goes to offset 0.
        let d = delta_from_curves(
            &[-1, 0],
            &[vec![Some(0.75), Some(0.5)], vec![Some(0.25), Some(0.5)]],
        )
        .expect("defined");
        assert_eq!(d.offset, 0);
    }

    #[test]
    fn macro_curve_extracts_values() {
        let labels = labels();
        let probs = block(&labels, &[0], 3);
        let curve = target_window_auroc(&probs, &[0], 3, &labels).expect("valid");
        let m = macro_curve(&curve);
        assert_eq!(m[0], curve[0].as_ref().map(|r| r.macro_auroc));
    }
}
