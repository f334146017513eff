//! Confidence intervals of a mean: Student's t, and the percentile bootstrap.
//!
//! [`mean_ci`] is the textbook interval `mean ± t(1 − α/2, n − 1) · s / √n` with the sample
//! standard deviation `s` (ddof = 1), the same as SciPy's
//! `stats.t.interval(level, df=n-1, loc=mean, scale=stats.sem(values))`. It is what the paper's
//! error bars (95 % over users) show. When every value is equal `s = 0` and the interval collapses
//! to the mean (SciPy returns NaN there, since a zero scale is invalid for it).
//!
//! [`logit_mean_ci`] is for values bounded by [0, 1] (AUROC, accuracy per user): the t-interval
//! of the logits `ln(v / (1 − v))` (each value clamped to [[`LOGIT_EPS`], 1 − [`LOGIT_EPS`]]),
//! mapped back through the logistic function, so it always lies inside (0, 1); the mean it
//! reports is the arithmetic mean of the values. SciPy: `expit(stats.t.interval(level, n − 1,
//! loc=mean(logit(v)), scale=stats.sem(logit(v))))`.
//!
//! [`bootstrap_mean_ci`] resamples the values (users) with replacement `n_resamples` times from a
//! seeded `ChaCha8Rng`, so a given seed always gives the same interval on every platform, and
//! takes the `(1 − level)/2` and `(1 + level)/2` quantiles of the resampled means with linear
//! interpolation between order statistics (NumPy's default `percentile` method).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use statrs::distribution::{ContinuousCDF, StudentsT};

use crate::error::{EvalError, Result};
use crate::probs::check_finite_f64;

/// A mean with its Student-t confidence interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeanCi {
    pub mean: f64,
    pub lower: f64,
    pub upper: f64,
    /// `upper − mean` = `t · sem`.
    pub half_width: f64,
    /// Sample standard deviation (ddof = 1).
    pub std_dev: f64,
    /// Standard error of the mean, `std_dev / √n`.
    pub sem: f64,
    pub n: usize,
    pub level: f64,
}

/// A mean with its percentile-bootstrap confidence interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BootstrapCi {
    /// The mean of the original values.
    pub mean: f64,
    pub lower: f64,
    pub upper: f64,
    pub n: usize,
    pub n_resamples: usize,
    pub level: f64,
    pub seed: u64,
}

fn check_level(level: f64) -> Result<()> {
    if level.is_finite() && level > 0.0 && level < 1.0 {
        Ok(())
    } else {
        Err(EvalError::InvalidLevel {
            what: "level",
            level,
        })
    }
}

fn mean_of(values: &[f64]) -> f64 {
    values.iter().sum::<f64>() / values.len() as f64
}

/// How far from 0 and 1 [`logit_mean_ci`] clamps a value before its logit (an AUROC of exactly
/// 1 has no finite logit).
pub const LOGIT_EPS: f64 = 1e-4;

/// Mean of `values` (each in [0, 1]) with the logit-scale Student-t interval at confidence
/// `level`, which stays inside (0, 1). `half_width` is half the interval's width (it is not
/// symmetric about the mean); `std_dev` and `sem` are those of the logits.
///
/// Errors as [`mean_ci`], and when a value lies outside [0, 1].
pub fn logit_mean_ci(values: &[f64], level: f64) -> Result<MeanCi> {
    check_finite_f64("values", values)?;
    if let Some(v) = values.iter().find(|v| !(0.0..=1.0).contains(*v)) {
        return Err(EvalError::InvalidArgument {
            what: "values",
            message: format!("{v} is outside [0, 1]: a logit interval is for proportions"),
        });
    }
    let logits: Vec<f64> = values
        .iter()
        .map(|v| {
            let v = v.clamp(LOGIT_EPS, 1.0 - LOGIT_EPS);
            (v / (1.0 - v)).ln()
        })
        .collect();
    let on_logits = mean_ci(&logits, level)?;
    let expit = |x: f64| 1.0 / (1.0 + (-x).exp());
    let (lower, upper) = (expit(on_logits.lower), expit(on_logits.upper));
    Ok(MeanCi {
        mean: mean_of(values),
        lower,
        upper,
        half_width: (upper - lower) / 2.0,
        ..on_logits
    })
}

/// Mean of `values` with its two-sided Student-t interval at confidence `level` (e.g. 0.95).
///
/// Errors when fewer than two values are given, a value is not finite, or `level` is not in
/// (0, 1).
pub fn mean_ci(values: &[f64], level: f64) -> Result<MeanCi> {
    check_level(level)?;
    if values.len() < 2 {
        return Err(EvalError::TooFewValues {
            what: "values",
            needed: 2,
            found: values.len(),
        });
    }
    check_finite_f64("values", values)?;
    let n = values.len();
    let mean = mean_of(values);
    let ss: f64 = values.iter().map(|v| (v - mean) * (v - mean)).sum();
    let std_dev = (ss / (n - 1) as f64).sqrt();
    let sem = std_dev / (n as f64).sqrt();
    let dist =
        StudentsT::new(0.0, 1.0, (n - 1) as f64).map_err(|e| EvalError::InvalidArgument {
            what: "values",
            message: format!("Student t with {} degrees of freedom: {e}", n - 1),
        })?;
    let t = dist.inverse_cdf(0.5 + level / 2.0);
    let half_width = t * sem;
    Ok(MeanCi {
        mean,
        lower: mean - half_width,
        upper: mean + half_width,
        half_width,
        std_dev,
        sem,
        n,
        level,
    })
}

/// NumPy's default (`linear`) quantile of sorted values.
fn quantile_sorted(sorted: &[f64], q: f64) -> f64 {
    let h = (sorted.len() - 1) as f64 * q;
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

/// Mean of `values` with a percentile-bootstrap interval from `n_resamples` resamples drawn with
/// `ChaCha8Rng::seed_from_u64(seed)`.
///
/// Errors when `values` is empty, a value is not finite, `n_resamples` is zero, or `level` is not
/// in (0, 1). One value gives the degenerate interval `[v, v]`.
pub fn bootstrap_mean_ci(
    values: &[f64],
    level: f64,
    n_resamples: usize,
    seed: u64,
) -> Result<BootstrapCi> {
    check_level(level)?;
    if values.is_empty() {
        return Err(EvalError::Empty { what: "values" });
    }
    if n_resamples == 0 {
        return Err(EvalError::InvalidArgument {
            what: "n_resamples",
            message: "need at least one resample".to_owned(),
        });
    }
    check_finite_f64("values", values)?;
    let n = values.len();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut means: Vec<f64> = (0..n_resamples)
        .map(|_| {
            let sum: f64 = (0..n).map(|_| values[rng.random_range(0..n)]).sum();
            sum / n as f64
        })
        .collect();
    means.sort_by(f64::total_cmp);
    Ok(BootstrapCi {
        mean: mean_of(values),
        lower: quantile_sorted(&means, (1.0 - level) / 2.0),
        upper: quantile_sorted(&means, (1.0 + level) / 2.0),
        n,
        n_resamples,
        level,
        seed,
    })
}

/// The interval of a mean of per-user shares that may be exactly 0 or 1 (the share of switches
/// recognised early, where some users have none): [`logit_mean_ci`] while every value lies
/// strictly inside (0, 1); otherwise [`mean_ci`] clipped to [0, 1], since clamped logits of
/// zeros drag a logit interval away from the arithmetic mean it is reported with.
pub fn share_mean_ci(values: &[f64], level: f64) -> Result<MeanCi> {
    if values.iter().all(|v| *v > 0.0 && *v < 1.0) {
        return logit_mean_ci(values, level);
    }
    let mut ci = mean_ci(values, level)?;
    ci.lower = ci.lower.max(0.0);
    ci.upper = ci.upper.min(1.0);
    Ok(ci)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(n: usize, seed: u64) -> Vec<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n).map(|_| 0.9 + 0.05 * rng.random::<f64>()).collect()
    }

    #[test]
    fn a_share_interval_is_logit_inside_and_clipped_t_with_zeros() {
        let inside = [0.2, 0.3, 0.4];
        assert_eq!(
            share_mean_ci(&inside, 0.95).expect("ci"),
            logit_mean_ci(&inside, 0.95).expect("ci")
        );
        // With zeros the clamped logits would put the interval below the mean; the t
        // interval holds it, clipped at 0.
        let zeros = [0.0, 0.0, 0.3, 0.1];
        let ci = share_mean_ci(&zeros, 0.95).expect("ci");
        let t = mean_ci(&zeros, 0.95).expect("ci");
        assert_eq!((ci.mean, ci.upper), (t.mean, t.upper));
        assert!(t.lower < 0.0 && ci.lower == 0.0);
        assert!(ci.lower <= ci.mean && ci.mean <= ci.upper);
    }

    #[test]
    fn t_interval_known_value() {
        // mean 3, s = √2.5, sem = √0.5, t(0.975, 4) = 2.7764451051977987.
        let ci = mean_ci(&[1.0, 2.0, 3.0, 4.0, 5.0], 0.95).expect("valid");
        assert_eq!(ci.mean, 3.0);
        let hw = 2.776_445_105_197_793_4 * 0.5f64.sqrt();
        assert!((ci.half_width - hw).abs() < 1e-9, "{}", ci.half_width);
        assert!((ci.lower - (3.0 - hw)).abs() < 1e-9);
    }

    #[test]
    fn interval_contains_mean_and_narrows_with_n() {
        let small = mean_ci(&sample(5, 1), 0.95).expect("valid");
        let large = mean_ci(&sample(500, 1), 0.95).expect("valid");
        for ci in [small, large] {
            assert!(ci.lower < ci.mean && ci.mean < ci.upper);
        }
        assert!(large.half_width < small.half_width / 5.0);
    }

    #[test]
    fn higher_level_is_wider() {
        let v = sample(12, 3);
        let a = mean_ci(&v, 0.90).expect("valid");
        let b = mean_ci(&v, 0.95).expect("valid");
        let c = mean_ci(&v, 0.99).expect("valid");
        assert!(a.half_width < b.half_width && b.half_width < c.half_width);
    }

    #[test]
    fn constant_values_collapse() {
        let ci = mean_ci(&[0.5, 0.5, 0.5], 0.95).expect("valid");
        assert_eq!((ci.lower, ci.mean, ci.upper), (0.5, 0.5, 0.5));
    }

    #[test]
    fn mean_ci_rejects_bad_input() {
        assert!(matches!(
            mean_ci(&[1.0], 0.95),
            Err(EvalError::TooFewValues { found: 1, .. })
        ));
        for level in [0.0, 1.0, -0.5, f64::NAN, 95.0] {
            assert!(matches!(
                mean_ci(&[1.0, 2.0], level),
                Err(EvalError::InvalidLevel { .. })
            ));
        }
        assert!(matches!(
            mean_ci(&[1.0, f64::INFINITY], 0.95),
            Err(EvalError::NonFinite { index: 1, .. })
        ));
    }

    #[test]
    fn bootstrap_is_deterministic_for_a_seed() {
        let v = sample(15, 4);
        let a = bootstrap_mean_ci(&v, 0.95, 2000, 42).expect("valid");
        let b = bootstrap_mean_ci(&v, 0.95, 2000, 42).expect("valid");
        assert_eq!(a, b);
        let c = bootstrap_mean_ci(&v, 0.95, 2000, 43).expect("valid");
        assert_ne!((a.lower, a.upper), (c.lower, c.upper));
    }

    #[test]
    fn bootstrap_contains_mean_and_is_near_t_interval() {
        let v = sample(40, 5);
        let boot = bootstrap_mean_ci(&v, 0.95, 4000, 7).expect("valid");
        let t = mean_ci(&v, 0.95).expect("valid");
        assert!(boot.lower < boot.mean && boot.mean < boot.upper);
        assert!((boot.upper - boot.lower) / (t.upper - t.lower) > 0.8);
        assert!((boot.upper - boot.lower) / (t.upper - t.lower) < 1.2);
    }

    #[test]
    fn bootstrap_edge_cases() {
        let one = bootstrap_mean_ci(&[0.7], 0.95, 10, 0).expect("valid");
        assert_eq!((one.lower, one.upper), (0.7, 0.7));
        assert!(matches!(
            bootstrap_mean_ci(&[], 0.95, 10, 0),
            Err(EvalError::Empty { .. })
        ));
        assert!(matches!(
            bootstrap_mean_ci(&[1.0], 0.95, 0, 0),
            Err(EvalError::InvalidArgument { .. })
        ));
        assert!(matches!(
            bootstrap_mean_ci(&[1.0], 1.5, 10, 0),
            Err(EvalError::InvalidLevel { .. })
        ));
    }

    #[test]
    fn quantile_matches_numpy_linear() {
        let s = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(quantile_sorted(&s, 0.0), 1.0);
        assert_eq!(quantile_sorted(&s, 1.0), 4.0);
        assert_eq!(quantile_sorted(&s, 0.5), 2.5);
        assert!((quantile_sorted(&s, 0.025) - 1.075).abs() < 1e-12);
    }
}
