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
use gaitcast_models::Predictor;

/// One sequence with a model's estimates: `probs[(t · width + w) · 3 + c]`, where `w` indexes
/// the offsets the model estimates (`2N + 1` of them, or just offset 0 for the forest).
pub struct Estimates<'a> {
    pub seq: &'a Sequence,
    pub probs: Vec<f32>,
    pub width: usize,
}

impl<'a> Estimates<'a> {
    /// `model`'s estimates of every step of `seq`: `width` = 2N + 1 for the networks, 1
    /// (offset 0) for the forest, whose steps before its first full window are uniform (never
    /// scored).
    pub fn of(model: &Predictor, seq: &'a Sequence) -> Result<Self, RunnerError> {
        Ok(Estimates {
            seq,
            probs: model.predict_sequence(seq)?,
            width: model.target_window().len(),
        })
    }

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

/// The macro and per-class AUROC rows of one offset. The macro row records how many classes
/// it averaged (`n_classes`): a scored set in which fewer than three classes occur averages
/// fewer one-vs-rest AUROCs, and says so. A scored set with a single class (or none) has no
/// AUROC: its macro row is an explicit missing value (`value` NULL, `n_classes` the classes
/// present), never a silently absent row.
fn auroc_rows(
    dataset: &str,
    user: &str,
    offset: i32,
    metric: &str,
    p: &[f32],
    l: &[Option<usize>],
    out: &mut Vec<MetricRow>,
) {
    let row = |class: &str, value: Option<f64>, n: i64, n_classes: i32| MetricRow {
        dataset: dataset.into(),
        user: user.into(),
        offset,
        metric: metric.into(),
        class: class.into(),
        value,
        n,
        n_classes: Some(n_classes),
    };
    let a = match ovr_macro_auroc_masked(p, 3, l) {
        Ok(a) => a,
        Err(_) => {
            let (scored, classes) = scored_and_classes(l);
            out.push(row("macro", None, scored, classes));
            return;
        }
    };
    let n = a.n_scored as i64;
    out.push(row(
        "macro",
        Some(a.macro_auroc),
        n,
        a.classes_used.len() as i32,
    ));
    for c in Class::ALL {
        if let Some(Some(v)) = a.per_class.get(c.index()) {
            out.push(row(c.name(), Some(*v), n, 1));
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
    dataset: &str,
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
        auroc_rows(dataset, user, offset, "auroc", &p, &l, &mut metrics);
    }
    for j in 0..=half as i32 {
        let (p, l) = gather(est, start, w0, j);
        auroc_rows(dataset, user, j, "auroc_repeat", &p, &l, &mut metrics);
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
            dataset: dataset.into(),
            user: user.into(),
            offset,
            metric: "accuracy".into(),
            class: "macro".into(),
            value: Some(accuracy),
            n: cm.total() as i64,
            n_classes: None,
        });
        for truth in Class::ALL {
            for pred in Class::ALL {
                confusion.push(ConfusionRow {
                    dataset: dataset.into(),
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

/// The macro AUROC at offset 0 over `est` (for the self-labelling days), with its sample count
/// and the number of classes it averaged (the classes present when there is no AUROC).
pub fn auroc_at_zero(est: &[Estimates<'_>], start: usize) -> (Option<f64>, i64, Option<i32>) {
    let Some(first) = est.first() else {
        return (None, 0, None);
    };
    let Some(w0) = first.index_of(0) else {
        return (None, 0, None);
    };
    let (p, l) = gather(est, start, w0, 0);
    match ovr_macro_auroc_masked(&p, 3, &l) {
        Ok(a) => (
            Some(a.macro_auroc),
            a.n_scored as i64,
            Some(a.classes_used.len() as i32),
        ),
        Err(_) => {
            let (scored, classes) = scored_and_classes(&l);
            (None, scored, Some(classes))
        }
    }
}

/// The macro AUROC of the estimates at `offset` over `est` (each compared with the label at
/// `t + offset`), or `None` when the model does not estimate that offset or the scored labels
/// hold fewer than two classes.
pub fn macro_auroc_at(est: &[Estimates<'_>], start: usize, offset: i32) -> Option<f64> {
    let w = est.first()?.index_of(offset)?;
    let (p, l) = gather(est, start, w, offset);
    ovr_macro_auroc_masked(&p, 3, &l)
        .ok()
        .map(|a| a.macro_auroc)
}

/// The number of scored labels and of distinct classes among them.
fn scored_and_classes(l: &[Option<usize>]) -> (i64, i32) {
    let mut present = [false; 3];
    for &c in l.iter().flatten() {
        if let Some(p) = present.get_mut(c) {
            *p = true;
        }
    }
    (
        l.iter().flatten().count() as i64,
        present.iter().filter(|&&b| b).count() as i32,
    )
}

/// The macro AUROC at offset 0 of `seqs` pooled (as one user named `user`), scored from step
/// `start`: what a forest's fit check and a selection's inner test read.
pub(crate) fn macro_auroc_at_k(
    fitted: &gaitcast_models::Predictor,
    dataset: &str,
    user: &str,
    seqs: &[&gaitcast_data::Sequence],
    start: usize,
    half: usize,
) -> Result<Option<f64>, RunnerError> {
    let est: Vec<Estimates<'_>> = seqs
        .iter()
        .map(|s| Estimates::of(fitted, s))
        .collect::<Result<_, _>>()?;
    let (m, _) = score_user(dataset, user, &est, start, half, &[])?;
    Ok(m.iter()
        .find(|r| r.metric == "auroc" && r.class == "macro" && r.offset == 0)
        .and_then(|r| r.value))
}

#[cfg(test)]
mod tests {
    use super::*;
    use gaitcast_data::{Label, UserId};

    /// A sequence with the given labels and a model whose offset-0 estimate ranks the true
    /// class first except at every fourth step (so AUROCs are below 1 but defined).
    fn scored(labels: &[Class]) -> (Sequence, Vec<f32>) {
        let n = labels.len();
        let seq = Sequence {
            id: "s".into(),
            user: UserId::new("u1").expect("id"),
            condition: "c".into(),
            rate_hz: 30.0,
            feature_names: vec!["x".into()],
            columns: vec![vec![0.0; n]],
            labels: labels.iter().map(|&c| Label::Class(c)).collect(),
            activity: vec![0; n],
        };
        let mut probs = Vec::with_capacity(n * 3);
        for (t, c) in labels.iter().enumerate() {
            let mut p = [0.2f32, 0.2, 0.2];
            let k = if t % 4 == 3 {
                (c.index() + 1) % 3
            } else {
                c.index()
            };
            p[k] = 0.6 + (t % 7) as f32 * 0.01;
            probs.extend_from_slice(&p);
        }
        (seq, probs)
    }

    fn macro_rows(labels: &[Class]) -> Vec<MetricRow> {
        let (seq, probs) = scored(labels);
        let est = [Estimates {
            seq: &seq,
            probs,
            width: 1,
        }];
        let (m, _) = score_user("ds", "u1", &est, 0, 0, &[]).expect("scores");
        m.into_iter()
            .filter(|r| r.metric == "auroc" && r.class == "macro" && r.offset == 0)
            .collect()
    }

    #[test]
    fn macro_rows_record_how_many_classes_they_average() {
        let three: Vec<Class> = (0..60).map(|t| Class::ALL[t / 20]).collect();
        let two: Vec<Class> = (0..60).map(|t| Class::ALL[t / 30]).collect();
        let r3 = macro_rows(&three);
        let r2 = macro_rows(&two);
        assert_eq!((r3.len(), r2.len()), (1, 1));
        assert_eq!(r3[0].n_classes, Some(3));
        assert_eq!(r2[0].n_classes, Some(2));
        assert!(r3[0].value.is_some_and(|v| v > 0.5 && v < 1.0));
        assert_eq!((r3[0].dataset.as_str(), r3[0].user.as_str()), ("ds", "u1"));
    }

    #[test]
    fn a_single_class_set_is_an_explicit_missing_value() {
        let one = vec![Class::ALL[1]; 40];
        let rows = macro_rows(&one);
        assert_eq!(rows.len(), 1, "present, not skipped");
        assert_eq!(rows[0].value, None);
        assert_eq!(rows[0].n_classes, Some(1));
        assert_eq!(rows[0].n, 40);
        let (seq, probs) = scored(&one);
        let est = [Estimates {
            seq: &seq,
            probs,
            width: 1,
        }];
        assert_eq!(auroc_at_zero(&est, 0), (None, 40, Some(1)));
    }

    /// Estimates of width `2·half + 1` that are perfect at every offset: the estimate for
    /// offset `o` made at step `t` puts 0.8 on the label at `t + o` (uniform beyond the ends).
    fn perfect(seq: &Sequence, half: usize) -> Estimates<'_> {
        let width = 2 * half + 1;
        let mut probs = Vec::with_capacity(seq.len() * width * 3);
        for t in 0..seq.len() {
            for w in 0..width {
                let o = w as isize - half as isize;
                match label_at(&seq.labels, t, o) {
                    Some(c) => {
                        let mut p = [0.1f32; 3];
                        p[c.index()] = 0.8;
                        probs.extend_from_slice(&p);
                    }
                    None => probs.extend_from_slice(&[1.0 / 3.0; 3]),
                }
            }
        }
        Estimates { seq, probs, width }
    }

    fn three_classes(n: usize) -> Vec<Class> {
        (0..n).map(|t| Class::ALL[(t / 10) % 3]).collect()
    }

    #[test]
    fn offsets_index_the_window_from_minus_n() {
        let (seq, _) = scored(&three_classes(30));
        let e = perfect(&seq, 2);
        assert_eq!((e.width, e.half()), (5, 2));
        assert_eq!(e.index_of(-2), Some(0));
        assert_eq!(e.index_of(0), Some(2));
        assert_eq!(e.index_of(2), Some(4));
        assert_eq!((e.index_of(3), e.index_of(-3)), (None, None));
        // Step 9's estimate of offset +1 is step 10's label (LG).
        assert_eq!(e.at(9, 3), &[0.1, 0.8, 0.1]);
        assert_eq!(e.at(9, 2), &[0.8, 0.1, 0.1]);
    }

    #[test]
    fn a_perfect_window_scores_one_at_every_offset_and_the_repeat_baseline_less() {
        let (seq, _) = scored(&three_classes(90));
        let est = [perfect(&seq, 2)];
        let (m, c) = score_user("ds", "u1", &est, 4, 2, &[1, 7]).expect("scores");
        let value = |metric: &str, offset: i32| {
            m.iter()
                .find(|r| r.metric == metric && r.class == "macro" && r.offset == offset)
                .and_then(|r| r.value)
        };
        for o in -2..=2 {
            assert_eq!(value("auroc", o), Some(1.0), "offset {o}");
        }
        assert_eq!(value("auroc_repeat", 0), Some(1.0));
        // Repeating the current estimate misses the changes ahead.
        assert!(value("auroc_repeat", 2).is_some_and(|v| v < 1.0));
        assert_eq!(
            value("auroc_repeat", -1),
            None,
            "the baseline looks ahead only"
        );
        // Scoring starts at step 4: 86 steps at offset 0, 84 with a label two steps ahead.
        let n = |metric: &str, offset: i32| {
            m.iter()
                .find(|r| r.metric == metric && r.class == "macro" && r.offset == offset)
                .map(|r| r.n)
        };
        assert_eq!(n("auroc", 0), Some(86));
        assert_eq!(n("auroc", 2), Some(84));
        // Accuracy and confusion at offset 0 and at +1; +7 is outside the window.
        assert_eq!(value("accuracy", 0), Some(1.0));
        assert_eq!(value("accuracy", 1), Some(1.0));
        assert_eq!(value("accuracy", 7), None);
        let offsets: std::collections::BTreeSet<i32> = c.iter().map(|r| r.offset).collect();
        assert_eq!(offsets.into_iter().collect::<Vec<_>>(), vec![0, 1]);
        let at0: Vec<&ConfusionRow> = c.iter().filter(|r| r.offset == 0).collect();
        assert_eq!(at0.len(), 9);
        assert_eq!(at0.iter().map(|r| r.count).sum::<i64>(), 86);
        assert!(
            at0.iter()
                .all(|r| (r.truth == r.predicted) == (r.count > 0))
        );
    }

    #[test]
    fn no_estimates_score_nothing() {
        let (m, c) = score_user("ds", "u1", &[], 0, 3, &[0]).expect("scores");
        assert!(m.is_empty() && c.is_empty());
        assert_eq!(auroc_at_zero(&[], 0), (None, 0, None));
    }

    #[test]
    fn auroc_at_zero_counts_the_scored_steps_after_start() {
        let (seq, _) = scored(&three_classes(60));
        let est = [perfect(&seq, 1)];
        assert_eq!(auroc_at_zero(&est, 10), (Some(1.0), 50, Some(3)));
        let (seq, probs) = scored(&three_classes(60));
        let est = [Estimates {
            seq: &seq,
            probs,
            width: 1,
        }];
        let (a, n, k) = auroc_at_zero(&est, 0);
        assert!(a.is_some_and(|v| v > 0.5 && v < 1.0));
        assert_eq!((n, k), (60, Some(3)));
    }

    #[test]
    fn estimates_of_a_forest_have_width_one() {
        use gaitcast_models::forest::ForestParams;
        use gaitcast_models::{ForestModel, Predictor};
        let (seq, _) = scored(&three_classes(90));
        let params = ForestParams::default()
            .n_trees(3)
            .min_samples_leaf(1)
            .check()
            .expect("valid");
        let forest =
            ForestModel::fit(&[&seq], &["x".to_string()], 5, &[0, 4], &params).expect("fits");
        let e = Estimates::of(&Predictor::Forest(forest), &seq).expect("estimates");
        assert_eq!((e.width, e.probs.len()), (1, 90 * 3));
        assert_eq!(e.index_of(0), Some(0));
        assert_eq!(e.index_of(1), None);
        assert_eq!(e.at(0, 0), &[1.0 / 3.0; 3], "no full window yet");
    }
}
