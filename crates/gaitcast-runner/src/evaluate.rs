//! Scoring a model's estimates on a user's sequences: AUROC per target-window offset (macro and
//! per class), the repeat-the-current-estimate baseline, accuracy and confusion matrices.
//!
//! Every model of an experiment is scored on the same steps: `k ≥ start`, where `start` is the
//! largest input window of the experiment's models minus one, so that a paired comparison
//! (Wilcoxon over users) compares like with like.

use crate::error::RunnerError;
use crate::results::{ConfusionRow, MetricRow};
use gaitcast_data::window::label_at;
use gaitcast_data::{Class, Sequence};
use gaitcast_eval::{confusion_matrix_masked, ovr_macro_auroc_masked};

/// One sequence with a model's estimates: `probs[(t · width + w) · 3 + c]`, where `w` indexes
/// the offsets the model estimates (`2N + 1` of them, or just offset 0 for the forest).
pub struct Estimates<'a> {
    pub seq: &'a Sequence,
    pub probs: Vec<f32>,
    pub width: usize,
}

impl Estimates<'_> {
    /// N of the model's window (0 for a current-time-only model).
    pub fn half(&self) -> usize {
        (self.width - 1) / 2
    }

    /// Position of `offset` among the model's outputs.
    pub fn index_of(&self, offset: i32) -> Option<usize> {
        let i = offset as i64 + self.half() as i64;
        (0..self.width as i64).contains(&i).then_some(i as usize)
    }

    /// The probabilities of `offset`'s estimate made at step `t`.
    pub fn at(&self, t: usize, w: usize) -> &[f32] {
        let i = (t * self.width + w) * 3;
        &self.probs[i..i + 3]
    }
}

/// Gathers (probabilities, label) over the scored steps for the estimate at output `w`,
/// compared with the label at `t + label_offset`.
fn gather(
    est: &[Estimates<'_>],
    start: usize,
    w: usize,
    label_offset: i32,
) -> (Vec<f32>, Vec<Option<usize>>) {
    let mut p = Vec::new();
    let mut l = Vec::new();
    for e in est {
        for t in start..e.seq.len() {
            p.extend_from_slice(e.at(t, w));
            l.push(label_at(&e.seq.labels, t, label_offset as isize).map(Class::index));
        }
    }
    (p, l)
}

fn auroc_rows(
    user: &str,
    offset: i32,
    metric: &str,
    p: &[f32],
    l: &[Option<usize>],
    out: &mut Vec<MetricRow>,
) {
    // An offset without two classes present has no AUROC; it is simply absent.
    let Ok(a) = ovr_macro_auroc_masked(p, 3, l) else {
        return;
    };
    let n = a.n_scored as i64;
    out.push(MetricRow {
        user: user.into(),
        offset,
        metric: metric.into(),
        class: "macro".into(),
        value: a.macro_auroc,
        n,
    });
    for c in Class::ALL {
        if let Some(Some(v)) = a.per_class.get(c.index()) {
            out.push(MetricRow {
                user: user.into(),
                offset,
                metric: metric.into(),
                class: c.name().into(),
                value: *v,
                n,
            });
        }
    }
}

/// Metrics and confusion matrices of one user's estimates.
///
/// - `auroc` at every offset the model estimates;
/// - `auroc_repeat` at offsets 0..=`half`: the estimate of offset 0 made at `k`, compared with
///   the label at `k + j` (the paper's "repeat the current estimate" baseline);
/// - `accuracy` and a confusion matrix at offset 0 and at each of `confusion_offsets` the
///   model estimates.
pub fn score_user(
    user: &str,
    est: &[Estimates<'_>],
    start: usize,
    half: usize,
    confusion_offsets: &[i32],
) -> Result<(Vec<MetricRow>, Vec<ConfusionRow>), RunnerError> {
    let mut metrics = Vec::new();
    let mut confusion = Vec::new();
    let Some(first) = est.first() else {
        return Ok((metrics, confusion));
    };
    let w0 = first
        .index_of(0)
        .ok_or_else(|| RunnerError::Plan("the model has no offset 0".into()))?;
    let h = first.half() as i32;
    for offset in -h..=h {
        let w = (offset + h) as usize;
        let (p, l) = gather(est, start, w, offset);
        auroc_rows(user, offset, "auroc", &p, &l, &mut metrics);
    }
    for j in 0..=half as i32 {
        let (p, l) = gather(est, start, w0, j);
        auroc_rows(user, j, "auroc_repeat", &p, &l, &mut metrics);
    }
    let mut offsets = vec![0];
    offsets.extend(
        confusion_offsets
            .iter()
            .copied()
            .filter(|o| *o != 0 && first.index_of(*o).is_some()),
    );
    for offset in offsets {
        let Some(w) = first.index_of(offset) else {
            continue;
        };
        let (p, l) = gather(est, start, w, offset);
        let Ok(cm) = confusion_matrix_masked(&p, 3, &l) else {
            continue;
        };
        let Some(accuracy) = cm.accuracy() else {
            continue;
        };
        metrics.push(MetricRow {
            user: user.into(),
            offset,
            metric: "accuracy".into(),
            class: "macro".into(),
            value: accuracy,
            n: cm.total() as i64,
        });
        for truth in Class::ALL {
            for pred in Class::ALL {
                confusion.push(ConfusionRow {
                    user: user.into(),
                    offset,
                    truth: truth.name().into(),
                    predicted: pred.name().into(),
                    count: cm.counts[truth.index()][pred.index()] as i64,
                });
            }
        }
    }
    Ok((metrics, confusion))
}

/// The macro AUROC at offset 0 over `est` (for the self-labelling days), with its sample count.
pub fn auroc_at_zero(est: &[Estimates<'_>], start: usize) -> (Option<f64>, i64) {
    let Some(first) = est.first() else {
        return (None, 0);
    };
    let Some(w0) = first.index_of(0) else {
        return (None, 0);
    };
    let (p, l) = gather(est, start, w0, 0);
    match ovr_macro_auroc_masked(&p, 3, &l) {
        Ok(a) => (Some(a.macro_auroc), a.n_scored as i64),
        Err(_) => (None, l.iter().filter(|x| x.is_some()).count() as i64),
    }
}
