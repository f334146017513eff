//! The Hodges–Lehmann estimate of a paired difference and its exact confidence interval, the
//! estimate and interval that go with the Wilcoxon signed-rank test.
//!
//! For paired differences `d₁ … dₙ` the Walsh averages are `(dᵢ + dⱼ) / 2` for `i ≤ j`
//! (`M = n(n+1)/2` of them). The estimate is their median; the two-sided interval at level
//! `1 − α` is `[W₍q₎, W₍M+1−q₎]` over the sorted averages, where `q` is the smallest value with
//! `P(T⁺ ≤ q) ≥ α/2` under the exact null distribution of the signed-rank statistic for `n`
//! untied ranks (at least 1). Its achieved level is `1 − 2·P(T⁺ ≤ q − 1)`: at least the asked
//! level, except where `n` is too small for any interval to reach it (then `q = 1`, the whole
//! range of the differences, and its level is said). This is `wilcox.test(d, conf.int = TRUE, exact = TRUE)` of R, which the
//! fixtures were generated with; R uses it when the differences hold no ties and no zeros.
//! Here it is used whatever the data (zeros are Walsh averages like any other value), so on
//! tied data the level is approximate.
//!
//! ```
//! use gaitcast_eval::hodges_lehmann;
//! let d = [0.02, 0.01, 0.03, -0.005, 0.015];
//! let hl = hodges_lehmann(&d, 0.95)?;
//! assert!((hl.estimate - 0.015).abs() < 1e-12);
//! assert!(hl.low <= hl.estimate && hl.estimate <= hl.high);
//! # Ok::<(), gaitcast_eval::EvalError>(())
//! ```

use serde::{Deserialize, Serialize};

use crate::error::{EvalError, Result};
use crate::probs::check_finite_f64;
use crate::wilcoxon::exact_pmf;

/// Largest `n` for which the exact interval is computed.
pub const MAX_HL_N: usize = 1000;

/// The Hodges–Lehmann estimate with its exact interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HodgesLehmann {
    /// The median of the Walsh averages.
    pub estimate: f64,
    pub low: f64,
    pub high: f64,
    /// The interval's achieved confidence level (at least the level asked for, unless `n` is
    /// too small to reach it).
    pub level: f64,
    /// The number of differences.
    pub n: usize,
}

impl HodgesLehmann {
    /// Whether the interval lies inside `(−margin, margin)`: equivalence at `margin`.
    pub fn within(&self, margin: f64) -> bool {
        self.low > -margin && self.high < margin
    }
}

/// The Hodges–Lehmann estimate of `d`'s centre with its two-sided exact interval at `level`
/// (for instance 0.95). Errors on no differences, a non-finite value, a level outside (0, 1),
/// or more than [`MAX_HL_N`] differences.
pub fn hodges_lehmann(d: &[f64], level: f64) -> Result<HodgesLehmann> {
    if d.is_empty() {
        return Err(EvalError::Empty {
            what: "differences",
        });
    }
    check_finite_f64("differences", d)?;
    if !(level > 0.0 && level < 1.0) {
        return Err(EvalError::InvalidArgument {
            what: "level",
            message: format!("the confidence level must be in (0, 1), got {level}"),
        });
    }
    let n = d.len();
    if n > MAX_HL_N {
        return Err(EvalError::InvalidArgument {
            what: "differences",
            message: format!("the exact interval is limited to {MAX_HL_N} differences, found {n}"),
        });
    }
    let mut walsh = Vec::with_capacity(n * (n + 1) / 2);
    for i in 0..n {
        for j in i..n {
            walsh.push((d[i] + d[j]) / 2.0);
        }
    }
    walsh.sort_by(f64::total_cmp);
    let m = walsh.len();
    let estimate = if m % 2 == 1 {
        walsh[m / 2]
    } else {
        (walsh[m / 2 - 1] + walsh[m / 2]) / 2.0
    };
    // q: the smallest value whose lower tail reaches α/2 (R's qsignrank), at least 1.
    let alpha = 1.0 - level;
    let pmf = exact_pmf(n);
    let mut cdf = 0.0;
    let mut q = pmf.len() - 1;
    for (v, p) in pmf.iter().enumerate() {
        cdf += p;
        // A relative tolerance as R's quantile search (`p * (1 + 64 ε)`).
        if cdf >= alpha / 2.0 * (1.0 - 64.0 * f64::EPSILON) {
            q = v;
            break;
        }
    }
    let q = q.max(1);
    let below: f64 = pmf[..q].iter().sum();
    Ok(HodgesLehmann {
        estimate,
        low: walsh[q - 1],
        high: walsh[m - q],
        level: 1.0 - 2.0 * below,
        n,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_estimate_is_the_median_of_the_walsh_averages() {
        // Walsh averages of [1, 3]: 1, 2, 3 → median 2.
        let hl = hodges_lehmann(&[1.0, 3.0], 0.95).expect("hl");
        assert_eq!(hl.estimate, 2.0);
        // n = 2: P(T+ ≤ 0) = 1/4 ≥ 0.025, so q = max(0, 1) = 1: the whole range, whose level
        // is only 1 − 2/4.
        assert_eq!((hl.low, hl.high), (1.0, 3.0));
        assert_eq!(hl.level, 0.5);
    }

    #[test]
    fn the_interval_holds_the_estimate_and_narrows_with_the_level() {
        let d: Vec<f64> = (0..12)
            .map(|i| (i as f64 * 0.37).sin() * 0.02 + 0.01)
            .collect();
        let wide = hodges_lehmann(&d, 0.99).expect("99 %");
        let narrow = hodges_lehmann(&d, 0.80).expect("80 %");
        assert!(wide.low <= narrow.low && narrow.high <= wide.high);
        assert!(narrow.low <= narrow.estimate && narrow.estimate <= narrow.high);
        assert!(wide.level >= 0.99 && narrow.level >= 0.80);
    }

    #[test]
    fn equivalence_needs_the_whole_interval_inside_the_margin() {
        let hl = HodgesLehmann {
            estimate: 0.0,
            low: -0.004,
            high: 0.012,
            level: 0.95,
            n: 14,
        };
        assert!(hl.within(0.02));
        assert!(!hl.within(0.01));
    }

    #[test]
    fn bad_input_is_refused() {
        assert!(hodges_lehmann(&[], 0.95).is_err());
        assert!(hodges_lehmann(&[f64::NAN], 0.95).is_err());
        assert!(hodges_lehmann(&[1.0], 1.0).is_err());
    }
}
