//! Small range checks shared by the validators; each names the field by its path.
//!
//! A failed check records its problem and returns a harmless stand-in value, so validation goes
//! on and reports every problem of a spec at once. A spec with any problem is never built, so
//! the stand-ins are never seen.

use crate::error::Problems;
use crate::path::FieldPath;

/// An integer `>= min`, as `usize`.
pub(crate) fn at_least(p: &mut Problems, path: &FieldPath, name: &str, v: i64, min: i64) -> usize {
    if v < min {
        p.push(path.clone(), format!("{name} must be >= {min}, got {v}"));
        return min.max(0) as usize;
    }
    usize::try_from(v).unwrap_or(usize::MAX)
}

/// A finite number `> 0`.
pub(crate) fn positive(p: &mut Problems, path: &FieldPath, name: &str, v: f64) -> f64 {
    if !(v.is_finite() && v > 0.0) {
        p.push(path.clone(), format!("{name} must be > 0, got {v}"));
    }
    v
}

/// A finite number `>= 0`.
pub(crate) fn non_negative(p: &mut Problems, path: &FieldPath, name: &str, v: f64) -> f64 {
    if !(v.is_finite() && v >= 0.0) {
        p.push(path.clone(), format!("{name} must be >= 0, got {v}"));
    }
    v
}

/// A number in `[0, 1)`, such as a dropout probability.
pub(crate) fn probability(p: &mut Problems, path: &FieldPath, name: &str, v: f64) -> f64 {
    if !(0.0..1.0).contains(&v) {
        p.push(path.clone(), format!("{name} must be in [0, 1), got {v}"));
    }
    v
}

/// An optional integer `>= min`.
pub(crate) fn optional_at_least(
    p: &mut Problems,
    path: &FieldPath,
    name: &str,
    v: Option<i64>,
    min: i64,
) -> Option<usize> {
    v.map(|v| at_least(p, path, name, v, min))
}

/// Names for identifiers (experiments, models): ASCII letters, digits, `-` and `_`, starting
/// with a letter or digit. No dots, so that a sweep key `model.param` splits unambiguously.
pub(crate) fn identifier(p: &mut Problems, path: &FieldPath, what: &str, v: &str) {
    let ok = v.chars().next().is_some_and(|c| c.is_ascii_alphanumeric())
        && v.chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
    if !ok {
        p.push(
            path.clone(),
            format!(
                "{what} {v:?} must be ASCII letters, digits, '-' or '_', starting with a letter or digit"
            ),
        );
    }
}

/// The first duplicate of a list, with its index.
pub(crate) fn first_duplicate<T: PartialEq>(items: &[T]) -> Option<(usize, &T)> {
    items
        .iter()
        .enumerate()
        .find(|(i, x)| items[..*i].contains(x))
}
