//! Metrics for gaitcast as pure functions over slices: no I/O, no global state, no panics on bad
//! input (every function validates and returns an [`EvalError`] naming the problem).
//!
//! - [`auroc`]: binary AUROC with scikit-learn's tie semantics, one-vs-rest macro AUROC (classes
//!   without positives or negatives are skipped and reported);
//! - [`offsets`]: AUROC per target-window offset, the repeat-the-current-estimate baseline, the
//!   mean over users and δ (the best offset);
//! - [`confusion`]: confusion matrices from argmax predictions, and their row-normalised form;
//! - [`wilcoxon`](mod@wilcoxon): the paired signed-rank test, mirroring `scipy.stats.wilcoxon`;
//! - [`hodges_lehmann`](mod@hodges_lehmann): the Hodges–Lehmann estimate of a paired difference
//!   with its exact interval, as R's `wilcox.test(conf.int = TRUE)`;
//! - [`ci`]: Student-t and percentile-bootstrap confidence intervals of a mean;
//! - [`multitest`]: Holm's step-down adjustment of a family of p-values, as statsmodels;
//! - [`paired`]: two models' user-level values paired by user, a declared comparison's test in
//!   its declared direction and Holm over the declared family (the headline and the report);
//! - [`probs`]: softmax and argmax over rows.
//!
//! Score matrices are flat row-major `&[f32]` with an explicit `n_classes`, or arrays of rows
//! `&[[f32; K]]`; labels are class indices (`usize`), or `Option<usize>` where some samples are
//! not scored. Statistics are computed in f64.
//!
//! ```
//! use gaitcast_eval::{ovr_macro_auroc_rows, wilcoxon, Alternative, WilcoxonOptions};
//! let probs = [[0.7, 0.2, 0.1], [0.2, 0.6, 0.2], [0.1, 0.3, 0.6], [0.5, 0.4, 0.1]];
//! let auroc = ovr_macro_auroc_rows(&probs, &[0, 1, 2, 0])?;
//! assert_eq!(auroc.macro_auroc, 1.0);
//!
//! // Per-user AUROC of two models: is the first one better?
//! let tcn = [0.96, 0.97, 0.95, 0.98, 0.93];
//! let rf = [0.92, 0.90, 0.94, 0.93, 0.91];
//! let opts = WilcoxonOptions { alternative: Alternative::Greater, ..Default::default() };
//! assert_eq!(wilcoxon(&tcn, &rf, &opts)?.p_value, 0.03125);
//! # Ok::<(), gaitcast_eval::EvalError>(())
//! ```

pub mod auroc;
pub mod ci;
pub mod confusion;
pub mod error;
pub mod friedman;
pub mod hodges_lehmann;
pub mod labels;
pub mod multitest;
pub mod offsets;
pub mod paired;
pub mod probs;
pub mod wilcoxon;

pub use auroc::{
    OvrAuroc, binary_auroc, ovr_macro_auroc, ovr_macro_auroc_masked, ovr_macro_auroc_rows,
};
pub use ci::{
    BootstrapCi, LOGIT_EPS, MeanCi, bootstrap_mean_ci, logit_mean_ci, mean_ci, share_mean_ci,
};
pub use confusion::{
    ConfusionMatrix, confusion_from_predictions, confusion_matrix, confusion_matrix_masked,
    confusion_matrix_rows,
};
pub use error::{EvalError, Result};
pub use friedman::{Friedman, friedman};
pub use hodges_lehmann::{HodgesLehmann, hodges_lehmann};
pub use labels::LabelCells;
pub use multitest::holm;
pub use offsets::{
    Delta, delta_from_curves, macro_curve, mean_curve, offset_labels, per_offset_auroc,
    repeat_current_auroc, select_delta, target_window_auroc,
};
pub use paired::{
    NonFinite, Paired, PairedTest, declared_test, holm_declared, paired_by_user, user_level,
    user_means,
};
pub use probs::{argmax, argmax_rows, softmax, softmax_rows};
pub use wilcoxon::{
    Alternative, WilcoxonMethod, WilcoxonMethodUsed, WilcoxonOptions, WilcoxonResult, wilcoxon,
    wilcoxon_differences,
};
