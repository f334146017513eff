//! The one error type of the eval crate.
//!
//! Every metric validates its input before computing anything, and every variant names the
//! argument (`what`) and, where there is one, the index of the offending element, so that a
//! caller can tell which array of which fold was wrong without a debugger. Nothing in this crate
//! panics on bad input.

/// Errors raised by the metrics when their input cannot give a defined result.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EvalError {
    /// An input that needs at least one element has none.
    #[error("{what}: empty input")]
    Empty { what: &'static str },

    /// Two inputs that must be parallel have different lengths.
    #[error("{what}: expected {expected} elements, found {found}")]
    LengthMismatch {
        what: &'static str,
        expected: usize,
        found: usize,
    },

    /// A flat probability (or logit) array whose length is not a multiple of the class count.
    #[error("{what}: length {len} is not a multiple of n_classes = {n_classes}")]
    RaggedRows {
        what: &'static str,
        len: usize,
        n_classes: usize,
    },

    /// A class count that cannot describe a classifier (zero, or one where two are needed).
    #[error("{what}: n_classes = {n_classes}, need at least {min}")]
    TooFewClasses {
        what: &'static str,
        n_classes: usize,
        min: usize,
    },

    /// A NaN or infinite value where a finite number is needed.
    #[error("{what}[{index}] is not finite ({value})")]
    NonFinite {
        what: &'static str,
        index: usize,
        value: f64,
    },

    /// A label that names no class.
    #[error("{what}[{index}] = {label} is not a class index (n_classes = {n_classes})")]
    LabelOutOfRange {
        what: &'static str,
        index: usize,
        label: usize,
        n_classes: usize,
    },

    /// Binary AUROC is undefined without both positives and negatives.
    #[error(
        "{what}: AUROC is undefined with {positives} positive(s) and {negatives} negative(s); \
         both classes must be present"
    )]
    SingleClass {
        what: &'static str,
        positives: usize,
        negatives: usize,
    },

    /// One-vs-rest AUROC where no class has both positives and negatives among the samples.
    #[error(
        "{what}: no class has both positives and negatives among {n_scored} scored sample(s); \
         macro AUROC is undefined"
    )]
    NoScorableClass { what: &'static str, n_scored: usize },

    /// Too few observations for the statistic (e.g. a t interval from one value).
    #[error("{what}: need at least {needed} value(s), found {found}")]
    TooFewValues {
        what: &'static str,
        needed: usize,
        found: usize,
    },

    /// Every paired difference is zero, so the signed-rank test has nothing to rank.
    #[error("{what}: all {n} differences are zero; the signed-rank test is undefined")]
    AllZeroDifferences { what: &'static str, n: usize },

    /// A confidence level outside the open interval (0, 1).
    #[error("{what}: confidence level {level} is not in (0, 1)")]
    InvalidLevel { what: &'static str, level: f64 },

    /// Any other argument outside its domain; `message` says what was expected.
    #[error("{what}: {message}")]
    InvalidArgument { what: &'static str, message: String },

    /// An error in the data of one offset of a target window; `position` is its index in the
    /// caller's list of offsets.
    #[error("offset #{position}: {source}")]
    AtOffset {
        position: usize,
        #[source]
        source: Box<EvalError>,
    },

    /// Two models to be compared over users have no user in common (both scored), so nothing can
    /// be paired; `a` and `b` are the models' names.
    #[error("no user has both a {a} and a {b} value")]
    NoPairs { a: String, b: String },

    /// No offset of a curve has a defined value for every user, so δ cannot be chosen.
    #[error("{what}: no offset has a defined AUROC for all {n_curves} curve(s)")]
    NoEligibleOffset { what: &'static str, n_curves: usize },
}

/// Result alias of the crate.
pub type Result<T> = std::result::Result<T, EvalError>;
