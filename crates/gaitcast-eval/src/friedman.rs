//! Friedman's test: do k models (treatments) score alike over n users (blocks)?
//!
//! Within each user the k values are ranked (ties get their average rank); with `R_j` the rank
//! sum of model j, the statistic is
//! `(12 / (n k (k + 1)) Σ R_j² − 3 n (k + 1)) / (1 − Σ (t³ − t) / (n k (k² − 1)))`, the
//! denominator correcting for ties (t: the size of each group of tied values within a user), and
//! the p-value is the upper tail of χ² with k − 1 degrees of freedom: SciPy's
//! `stats.friedmanchisquare(*columns)` (checked on fixed vectors to 1e-12,
//! `tests/fixtures/make_friedman_fixtures.py`). Where it rejects, the pairs are tested with the
//! paired Wilcoxon test and Holm's adjustment ([`crate::holm`]), as the report does.

use statrs::distribution::{ChiSquared, ContinuousCDF};

use crate::error::{EvalError, Result};

/// The outcome of Friedman's test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Friedman {
    pub statistic: f64,
    pub p_value: f64,
    /// Users (blocks).
    pub n: usize,
    /// Models (treatments).
    pub k: usize,
}

/// Friedman's test over `blocks`: one slice per user holding its k models' values, in the same
/// model order. Errors with fewer than 3 models or 2 users, blocks of unequal length, a value
/// that is not finite, or every user's values all tied.
pub fn friedman(blocks: &[Vec<f64>]) -> Result<Friedman> {
    let n = blocks.len();
    let k = blocks.first().map_or(0, Vec::len);
    if k < 3 || n < 2 {
        return Err(EvalError::InvalidArgument {
            what: "blocks",
            message: format!(
                "Friedman's test needs at least 3 models and 2 users, got {k} and {n}"
            ),
        });
    }
    let mut rank_sums = vec![0.0; k];
    let mut ties = 0.0;
    for (i, b) in blocks.iter().enumerate() {
        if b.len() != k {
            return Err(EvalError::InvalidArgument {
                what: "blocks",
                message: format!("user {i} has {} values, the first has {k}", b.len()),
            });
        }
        if let Some(v) = b.iter().find(|v| !v.is_finite()) {
            return Err(EvalError::InvalidArgument {
                what: "blocks",
                message: format!("user {i} has the value {v}"),
            });
        }
        let mut order: Vec<usize> = (0..k).collect();
        order.sort_by(|&a, &c| b[a].total_cmp(&b[c]));
        let mut j = 0;
        while j < k {
            let mut e = j;
            while e + 1 < k && b[order[e + 1]] == b[order[j]] {
                e += 1;
            }
            let t = (e - j + 1) as f64;
            let rank = (j + e) as f64 / 2.0 + 1.0;
            for &m in &order[j..=e] {
                rank_sums[m] += rank;
            }
            ties += t * t * t - t;
            j = e + 1;
        }
    }
    let (nf, kf) = (n as f64, k as f64);
    let ss: f64 = rank_sums.iter().map(|r| r * r).sum();
    let correction = 1.0 - ties / (nf * kf * (kf * kf - 1.0));
    if correction <= 0.0 {
        return Err(EvalError::InvalidArgument {
            what: "blocks",
            message: "every user scores every model the same: nothing to test".into(),
        });
    }
    let statistic = (12.0 / (nf * kf * (kf + 1.0)) * ss - 3.0 * nf * (kf + 1.0)) / correction;
    let chi2 = ChiSquared::new(kf - 1.0).map_err(|e| EvalError::InvalidArgument {
        what: "blocks",
        message: format!("chi-squared with {} degrees of freedom: {e}", k - 1),
    })?;
    Ok(Friedman {
        statistic,
        p_value: chi2.sf(statistic),
        n,
        k,
    })
}
