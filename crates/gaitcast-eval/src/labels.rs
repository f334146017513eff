//! Self-labels against the truth: how many samples a labelling added, and how many agree.

/// Added labels against the truth: `[truth][label]`, truth 0..3 the classes and 3 no walking
/// label, label 0..3 the classes and 3 no label; every sample counted once.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LabelCells(pub [[i64; 4]; 4]);

impl LabelCells {
    /// The names of the truth and label indices, as `pseudo_labels` spells them.
    pub const NAMES: [&'static str; 4] = ["SA", "LG", "SD", "none"];

    /// The index of a `pseudo_labels` truth or label name.
    pub fn index_of(name: &str) -> Option<usize> {
        Self::NAMES.iter().position(|n| *n == name)
    }

    /// The number of samples counted.
    pub fn total(&self) -> i64 {
        self.0.iter().flatten().sum()
    }

    pub fn add(&mut self, other: &LabelCells) {
        for (row, add) in self.0.iter_mut().zip(other.0) {
            for (c, a) in row.iter_mut().zip(add) {
                *c += a;
            }
        }
    }

    /// Labelled samples whose truth is in `truth` (0..3 walking, 3..4 none).
    fn labelled(&self, truth: std::ops::Range<usize>) -> i64 {
        self.0[truth]
            .iter()
            .map(|r| r[..3].iter().sum::<i64>())
            .sum()
    }

    /// Agreement with the truth on the labelled samples that have a walking label.
    pub fn accuracy(&self) -> Option<f64> {
        let scored = self.labelled(0..3);
        let agree: i64 = (0..3).map(|c| self.0[c][c]).sum();
        (scored > 0).then(|| agree as f64 / scored as f64)
    }

    /// The share of the samples that received a label.
    pub fn coverage(&self) -> f64 {
        self.labelled(0..4) as f64 / self.total().max(1) as f64
    }

    /// The share of the labelled samples that have no walking label (standing, turning, …).
    pub fn without_truth(&self) -> Option<f64> {
        let labelled = self.labelled(0..4);
        (labelled > 0).then(|| self.labelled(3..4) as f64 / labelled as f64)
    }
}
