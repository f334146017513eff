//! Window features: six statistics per signal over the last `window` samples of every step.

use super::{ForestError, Result, STAT_NAMES, STATS_PER_SIGNAL};
use gaitcast_data::{Label, Sequence};

/// The six statistics of one window, in [`STAT_NAMES`] order. Mean and standard deviation are
/// computed in `f64` (two passes); a NaN in the window makes min, max, mean and std NaN.
fn window_stats(w: &[f32]) -> [f32; STATS_PER_SIGNAL] {
    let first = w[0];
    let last = w[w.len() - 1];
    let mut min = first;
    let mut max = first;
    let mut sum = 0.0f64;
    for &v in w {
        min = min.min(v);
        max = max.max(v);
        sum += f64::from(v);
    }
    // `f32::min` skips NaN; a NaN anywhere poisons the sum, and then min and max too.
    if sum.is_nan() {
        min = f32::NAN;
        max = f32::NAN;
    }
    let n = w.len() as f64;
    let mean = sum / n;
    let var = w
        .iter()
        .map(|&v| {
            let d = f64::from(v) - mean;
            d * d
        })
        .sum::<f64>()
        / n;
    [first, last, min, max, mean as f32, var.sqrt() as f32]
}

/// Window features of every step of `seq` that has a full window.
///
/// Returns the row-major feature matrix (`steps.len() × 6·features.len()`, see the module doc
/// for the order) and the steps `k` (`window − 1 ..seq.len()`). A sequence shorter than the
/// window, or a `window` of 0, gives no rows.
///
/// # Panics
///
/// When a feature index is not a column of `seq` or a column is shorter than the labels; use
/// [`labelled_windows`], which checks, for input not known to be well formed.
pub fn window_features(
    seq: &Sequence,
    features: &[usize],
    window: usize,
) -> (Vec<f32>, Vec<usize>) {
    let n = seq.len();
    if window == 0 || n < window {
        return (Vec::new(), Vec::new());
    }
    let steps: Vec<usize> = (window - 1..n).collect();
    let width = features.len() * STATS_PER_SIGNAL;
    let mut x = vec![0.0f32; steps.len() * width];
    for (j, &f) in features.iter().enumerate() {
        let col = &seq.columns[f][..n];
        for (row, &k) in x.chunks_exact_mut(width).zip(&steps) {
            let stats = window_stats(&col[k + 1 - window..=k]);
            row[j * STATS_PER_SIGNAL..(j + 1) * STATS_PER_SIGNAL].copy_from_slice(&stats);
        }
    }
    (x, steps)
}

/// Column names of the window features: `<signal>_<stat>` for each selected feature of `seq`.
pub fn feature_names(seq: &Sequence, features: &[usize]) -> Vec<String> {
    features
        .iter()
        .flat_map(|&f| {
            let signal = seq
                .feature_names
                .get(f)
                .cloned()
                .unwrap_or_else(|| format!("f{f}"));
            STAT_NAMES.iter().map(move |s| format!("{signal}_{s}"))
        })
        .collect()
}

/// Where a row of [`LabelledWindows`] comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WindowOrigin {
    /// Position of the sequence in the input of [`labelled_windows`].
    pub sequence: usize,
    /// The step `k` of that sequence.
    pub step: usize,
}

/// Window features with their class labels, over many sequences.
#[derive(Debug, Clone, PartialEq)]
pub struct LabelledWindows {
    /// Row-major, `len() × n_features`.
    pub x: Vec<f32>,
    /// Class index ([`Class::index`]) at the window's last step.
    pub y: Vec<usize>,
    pub n_features: usize,
    /// The column names (from the first sequence).
    pub names: Vec<String>,
    pub origin: Vec<WindowOrigin>,
}

impl LabelledWindows {
    /// Number of rows.
    pub fn len(&self) -> usize {
        self.y.len()
    }

    pub fn is_empty(&self) -> bool {
        self.y.is_empty()
    }

    /// Rows per class, in [`Class::ALL`] order.
    pub fn class_counts(&self) -> [usize; 3] {
        let mut c = [0usize; 3];
        for &y in &self.y {
            c[y] += 1;
        }
        c
    }
}

/// Window features and labels of every step with a full window and a class label, over `seqs`.
///
/// Steps labelled [`Label::Excluded`] are skipped (their samples still fill other steps'
/// windows, since time stays continuous). Errors when `window` is 0, `features` is empty, a
/// sequence is malformed, a feature index is not a column, or the sequences name the selected
/// columns differently.
pub fn labelled_windows<'a>(
    seqs: impl IntoIterator<Item = &'a Sequence>,
    features: &[usize],
    window: usize,
) -> Result<LabelledWindows> {
    if window == 0 {
        return Err(ForestError::Window(
            "the window must hold at least one sample".into(),
        ));
    }
    if features.is_empty() {
        return Err(ForestError::Window("no signal selected".into()));
    }
    let mut out = LabelledWindows {
        x: Vec::new(),
        y: Vec::new(),
        n_features: features.len() * STATS_PER_SIGNAL,
        names: Vec::new(),
        origin: Vec::new(),
    };
    let mut signal_names: Option<Vec<String>> = None;
    for (si, seq) in seqs.into_iter().enumerate() {
        seq.check_shape().map_err(|reason| ForestError::Sequence {
            id: seq.id.clone(),
            reason,
        })?;
        if let Some(&f) = features.iter().find(|&&f| f >= seq.columns.len()) {
            return Err(ForestError::Sequence {
                id: seq.id.clone(),
                reason: format!(
                    "feature {f} is not one of its {} columns",
                    seq.columns.len()
                ),
            });
        }
        let names: Vec<String> = features
            .iter()
            .map(|&f| seq.feature_names[f].clone())
            .collect();
        match &signal_names {
            None => {
                out.names = feature_names(seq, features);
                signal_names = Some(names);
            }
            Some(first) if *first != names => {
                return Err(ForestError::Sequence {
                    id: seq.id.clone(),
                    reason: format!(
                        "selected columns are {names:?}, earlier sequences had {first:?}"
                    ),
                });
            }
            Some(_) => {}
        }
        let (x, steps) = window_features(seq, features, window);
        let width = out.n_features;
        for (row, &k) in x.chunks_exact(width).zip(&steps) {
            if let Label::Class(c) = seq.labels[k] {
                out.x.extend_from_slice(row);
                out.y.push(c.index());
                out.origin.push(WindowOrigin {
                    sequence: si,
                    step: k,
                });
            }
        }
    }
    Ok(out)
}
