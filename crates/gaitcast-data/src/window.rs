//! Input windows and target-window labels, in the paper's notation.
//!
//! At step `k` a model sees the input window `f[k−M..=k]` (M + 1 samples) and estimates the
//! target window `c[k−N..=k+N]` (2N + 1 offsets). Two edge rules apply:
//!
//! - an offset `j` whose step `k + j` lies outside the sequence, or whose sample is
//!   [`Label::Excluded`], has no target: it is neither trained on nor scored (`None`, or −1 in
//!   the dense matrix);
//! - a step whose input window would start before the sequence is handled by [`EdgePolicy`]:
//!   either it is not used at all, or the causal model sees the sequence start padded (the TCN's
//!   zero padding) and the step is used.

use crate::schema::{Class, Label};
use std::ops::Range;

/// The target window: offsets −N..=N around the current step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TargetWindow {
    /// N, the half-width in samples.
    pub half: usize,
}

impl TargetWindow {
    pub fn new(half: usize) -> Self {
        Self { half }
    }

    /// 2N + 1.
    pub fn len(&self) -> usize {
        2 * self.half + 1
    }

    pub fn is_empty(&self) -> bool {
        false
    }

    /// The offsets, from −N to +N.
    pub fn offsets(&self) -> impl Iterator<Item = isize> + use<> {
        let n = self.half as isize;
        -n..=n
    }

    /// Position of `offset` in the window (0 for −N, N for 0, 2N for +N).
    pub fn index_of(&self, offset: isize) -> Option<usize> {
        let i = offset + self.half as isize;
        (0..self.len() as isize).contains(&i).then_some(i as usize)
    }

    /// The offset at position `index`.
    pub fn offset_at(&self, index: usize) -> isize {
        index as isize - self.half as isize
    }
}

/// The label of step `t + offset`, if it exists and is scored.
pub fn label_at(labels: &[Label], t: usize, offset: isize) -> Option<Class> {
    let s = t as isize + offset;
    if s < 0 || s >= labels.len() as isize {
        return None;
    }
    labels[s as usize].class()
}

/// Target labels of step `t`, one per offset from −N to +N.
pub fn target_labels(labels: &[Label], t: usize, window: TargetWindow) -> Vec<Option<Class>> {
    window.offsets().map(|j| label_at(labels, t, j)).collect()
}

/// Dense targets of a whole sequence, row-major `[t][offset index]`, class index or −1 where
/// there is no target. This is what the training loss consumes for all steps in one pass.
pub fn target_matrix(labels: &[Label], window: TargetWindow) -> Vec<i8> {
    let mut out = Vec::with_capacity(labels.len() * window.len());
    for t in 0..labels.len() {
        out.extend(
            window
                .offsets()
                .map(|j| label_at(labels, t, j).map_or(-1, |c| c.index() as i8)),
        );
    }
    out
}

/// How to treat steps whose input window would begin before the sequence.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EdgePolicy {
    /// Use only steps with a full input window (`k ≥ M`).
    FullWindowOnly,
    /// Use every step; the model sees a padded start (causal zero padding).
    PadStart,
}

/// The input window: the last M + 1 samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InputWindow {
    /// M + 1.
    pub size: usize,
}

impl InputWindow {
    pub fn new(size: usize) -> Self {
        Self { size: size.max(1) }
    }

    /// M.
    pub fn history(&self) -> usize {
        self.size - 1
    }

    /// Range of input samples for step `t`, clipped at the sequence start.
    pub fn span(&self, t: usize) -> Range<usize> {
        t.saturating_sub(self.history())..t + 1
    }
}

/// The steps of a sequence of `len` samples that a model is evaluated (or trained) at.
pub fn usable_steps(len: usize, input: InputWindow, policy: EdgePolicy) -> Range<usize> {
    match policy {
        EdgePolicy::PadStart => 0..len,
        EdgePolicy::FullWindowOnly => input.history().min(len)..len,
    }
}

/// Usable steps whose own label (offset 0) is scored.
pub fn scored_steps(labels: &[Label], input: InputWindow, policy: EdgePolicy) -> Vec<usize> {
    usable_steps(labels.len(), input, policy)
        .filter(|&t| labels[t] != Label::Excluded)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const SA: Label = Label::Class(Class::SA);
    const LG: Label = Label::Class(Class::LG);
    const X: Label = Label::Excluded;

    #[test]
    fn window_arithmetic() {
        let w = TargetWindow::new(60);
        assert_eq!(w.len(), 121);
        assert_eq!(w.index_of(-60), Some(0));
        assert_eq!(w.index_of(0), Some(60));
        assert_eq!(w.index_of(60), Some(120));
        assert_eq!(w.index_of(61), None);
        assert_eq!(w.index_of(-61), None);
        assert_eq!(w.offset_at(50), -10);
        assert_eq!(w.offsets().count(), 121);
    }

    #[test]
    fn targets_respect_edges_and_exclusions() {
        let labels = [SA, SA, X, LG, LG];
        let w = TargetWindow::new(2);
        assert_eq!(
            target_labels(&labels, 0, w),
            vec![None, None, Some(Class::SA), Some(Class::SA), None]
        );
        assert_eq!(
            target_labels(&labels, 4, w),
            vec![None, Some(Class::LG), Some(Class::LG), None, None]
        );
        let m = target_matrix(&labels, w);
        assert_eq!(m.len(), 5 * 5);
        assert_eq!(&m[..5], &[-1, -1, 0, 0, -1]);
        // Row t=2 (its own sample excluded): offsets −2..2 → SA, SA, −, LG, LG.
        assert_eq!(&m[10..15], &[0, 0, -1, 1, 1]);
    }

    #[test]
    fn input_windows_and_usable_steps() {
        let i = InputWindow::new(57);
        assert_eq!(i.history(), 56);
        assert_eq!(i.span(10), 0..11);
        assert_eq!(i.span(100), 44..101);
        assert_eq!(usable_steps(100, i, EdgePolicy::FullWindowOnly), 56..100);
        assert_eq!(usable_steps(30, i, EdgePolicy::FullWindowOnly), 30..30);
        assert_eq!(usable_steps(30, i, EdgePolicy::PadStart), 0..30);
        let labels = [SA, X, LG, LG];
        assert_eq!(
            scored_steps(&labels, InputWindow::new(2), EdgePolicy::FullWindowOnly),
            vec![2, 3]
        );
        assert_eq!(
            scored_steps(&labels, InputWindow::new(2), EdgePolicy::PadStart),
            vec![0, 2, 3]
        );
    }
}
