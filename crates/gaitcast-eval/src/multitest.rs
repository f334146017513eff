//! Multiple-testing correction: Holm's step-down adjustment (Holm–Bonferroni), as
//! `statsmodels.stats.multitest.multipletests(p, method="holm")` computes it.
//!
//! With the `m` p-values sorted ascending, `p(1) <= … <= p(m)`, the adjusted value of the `i`-th
//! (1-based) is `min(1, max_{j <= i} (m − j + 1) · p(j))`: each is multiplied by the number of
//! hypotheses not yet rejected, and the running maximum keeps the adjusted values in the order
//! of the raw ones, so rejecting "adjusted p <= α" is exactly Holm's procedure (reject in order
//! until the first `p(i) > α / (m − i + 1)`). It controls the family-wise error rate at α under
//! any dependence between the tests, which is why a report uses it for a *declared* family of
//! comparisons on the same users.
//!
//! ```
//! use gaitcast_eval::holm;
//! // Two declared comparisons: TCN > RF (p = 0.03125) and Transformer > RF (p = 0.0625).
//! let adjusted = holm(&[0.03125, 0.0625])?;
//! assert_eq!(adjusted, [0.0625, 0.0625]);
//! # Ok::<(), gaitcast_eval::EvalError>(())
//! ```

use crate::error::{EvalError, Result};

/// Holm-adjusted p-values, in the order of `p`. Ties keep their input order (the adjusted
/// values of tied p-values are equal either way). An empty family gives an empty result.
///
/// Errors when a p-value is NaN or outside `[0, 1]`.
pub fn holm(p: &[f64]) -> Result<Vec<f64>> {
    for (index, &v) in p.iter().enumerate() {
        if !(0.0..=1.0).contains(&v) {
            return Err(EvalError::InvalidArgument {
                what: "p",
                message: format!("p[{index}] = {v} is not a probability in [0, 1]"),
            });
        }
    }
    let m = p.len();
    let mut order: Vec<usize> = (0..m).collect();
    // A stable sort: equal p-values keep their order, as numpy's mergesort does in statsmodels.
    order.sort_by(|&a, &b| p[a].total_cmp(&p[b]));
    let mut adjusted = vec![0.0; m];
    let mut running = 0.0_f64;
    for (rank, &i) in order.iter().enumerate() {
        running = running.max((m - rank) as f64 * p[i]);
        adjusted[i] = running.min(1.0);
    }
    Ok(adjusted)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refuses_values_that_are_not_probabilities() {
        assert!(holm(&[0.1, f64::NAN]).is_err());
        assert!(holm(&[1.5]).is_err());
        assert!(holm(&[-0.01]).is_err());
        assert_eq!(holm(&[]), Ok(Vec::new()));
    }

    #[test]
    fn adjusted_values_never_fall_below_the_raw_ones() {
        let p = [0.2, 0.001, 0.04, 0.04, 0.9];
        let a = holm(&p).expect("valid");
        for (raw, adj) in p.iter().zip(&a) {
            assert!(adj >= raw && *adj <= 1.0, "{raw} -> {adj}");
        }
        // The smallest p is multiplied by the family size.
        assert_eq!(a[1], 0.005);
    }
}
