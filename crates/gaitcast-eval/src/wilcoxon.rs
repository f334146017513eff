//! Wilcoxon signed-rank test for paired samples, mirroring `scipy.stats.wilcoxon` (SciPy 1.17)
//! with its defaults `zero_method="wilcox"`, `correction=False`, `method="auto"`.
//!
//! The test ranks the absolute paired differences `d = x − y` (average ranks for ties) and sums
//! the ranks of the positive ones, W+ (`r_plus`); W− is the sum for the negative ones.
//!
//! - **Zeros** (`d == 0`) are dropped before ranking (`zero_method="wilcox"`); `n` is the number
//!   of non-zero differences that remain.
//! - **Statistic** (SciPy's convention): `min(W+, W−)` for [`Alternative::TwoSided`], W+ for
//!   [`Alternative::Greater`] and [`Alternative::Less`].
//! - **`method = Auto`** resolves exactly as SciPy 1.17 does, where `len` is the number of pairs
//!   *including* zeros: `len > 50` → asymptotic; otherwise with no ties and no zeros → exact;
//!   otherwise (ties or zeros) `len <= 13` → permutation, and `len > 13` → asymptotic.
//!   (SciPy ≥ 1.13 uses a permutation test where older releases fell back to the normal
//!   approximation; with `len <= 13` all 2^len sign flips fit in its default 9999 resamples, so the
//!   test is exhaustive and deterministic, which is what is computed here.)
//! - **Exact**: the null distribution of W+ for `n` untied ranks (all 2^n sign patterns equally
//!   likely). Forced onto tied data it is only approximate; like SciPy, a non-integral W+ is
//!   rounded up for the lower tail and down for the upper tail (conservative).
//! - **Permutation** (exhaustive): the null distribution of W+ over all sign flips of the
//!   *observed* ranks, so it is exact under ties. Computed by dynamic programming over doubled
//!   (integral) ranks rather than enumeration; a null value within `100·ε·|W+|` of the observed
//!   one counts as equal, as in `scipy.stats.permutation_test`.
//! - **Asymptotic**: `z = (W+ − n(n+1)/4) / σ` with the tie correction
//!   `σ² = (n(n+1)(2n+1) − Σ(t³ − t)/2) / 24` over tie groups of size `t`, optionally with a
//!   continuity correction of 0.5 towards the null (`correction`, off by default as in SciPy).
//! - **Two-sided p** is twice the smaller one-sided p, clipped to 1.
//!
//! Five users who all favour one model (n = 5, W+ = 15, exact) give p = 1/32 = 0.03125 for
//! `Greater` and 0.0625 two-sided, the paper's number.
//!
//! ```
//! use gaitcast_eval::wilcoxon::{wilcoxon, Alternative, WilcoxonOptions};
//! let tcn = [0.96, 0.97, 0.95, 0.98, 0.93];
//! let rf = [0.92, 0.90, 0.94, 0.93, 0.91];
//! let opts = WilcoxonOptions { alternative: Alternative::Greater, ..Default::default() };
//! let r = wilcoxon(&tcn, &rf, &opts)?;
//! assert_eq!(r.p_value, 0.03125);
//! # Ok::<(), gaitcast_eval::EvalError>(())
//! ```

use serde::{Deserialize, Serialize};
use statrs::function::gamma::checked_gamma_ur;

use crate::error::{EvalError, Result};
use crate::probs::check_finite_f64;

/// The alternative hypothesis about the differences `d = x − y`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Alternative {
    /// The distribution of `d` is not symmetric about zero.
    #[default]
    TwoSided,
    /// `d` tends to be positive (`x` larger): W+ is large.
    Greater,
    /// `d` tends to be negative (`x` smaller): W+ is small.
    Less,
}

/// How the p-value is to be computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WilcoxonMethod {
    /// SciPy's `method="auto"` rule (see the module docs).
    #[default]
    Auto,
    /// The exact null distribution of untied ranks.
    Exact,
    /// The normal approximation with tie correction.
    Asymptotic,
    /// Exhaustive sign-flip permutation of the observed ranks.
    Permutation,
}

/// The method that produced a p-value (`Auto` resolved).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WilcoxonMethodUsed {
    Exact,
    Asymptotic,
    Permutation,
}

/// Options of the test; the default is SciPy's (two-sided, auto, no continuity correction).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct WilcoxonOptions {
    pub alternative: Alternative,
    pub method: WilcoxonMethod,
    /// Continuity correction of the normal approximation (ignored by the other methods).
    pub correction: bool,
}

/// Outcome of the signed-rank test.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WilcoxonResult {
    /// SciPy's statistic: `min(W+, W−)` two-sided, W+ one-sided.
    pub statistic: f64,
    pub p_value: f64,
    /// Sum of the ranks of the positive differences.
    pub r_plus: f64,
    /// Sum of the ranks of the negative differences.
    pub r_minus: f64,
    /// Number of non-zero differences ranked.
    pub n: usize,
    /// Number of zero differences dropped.
    pub n_zeros: usize,
    /// Whether some non-zero absolute differences are tied.
    pub has_ties: bool,
    pub method: WilcoxonMethodUsed,
    /// The normal deviate when the asymptotic method was used (after any continuity correction;
    /// `−|z|` for two-sided, as SciPy's `zstatistic`).
    pub z: Option<f64>,
}

/// Largest `n` for which the exact and permutation distributions are computed (their cost grows
/// as n³); beyond it ask for [`WilcoxonMethod::Asymptotic`] (or use `Auto`).
pub const MAX_EXACT_N: usize = 1000;

/// Signed-rank test of paired samples `x` and `y` (differences `x − y`).
///
/// Errors when the slices differ in length or are empty, a value is not finite, every difference
/// is zero, or an exact/permutation distribution is requested for more than [`MAX_EXACT_N`]
/// non-zero differences.
pub fn wilcoxon(x: &[f64], y: &[f64], options: &WilcoxonOptions) -> Result<WilcoxonResult> {
    if x.len() != y.len() {
        return Err(EvalError::LengthMismatch {
            what: "y",
            expected: x.len(),
            found: y.len(),
        });
    }
    check_finite_f64("x", x)?;
    check_finite_f64("y", y)?;
    let d: Vec<f64> = x.iter().zip(y).map(|(a, b)| a - b).collect();
    wilcoxon_differences(&d, options)
}

/// Signed-rank test of paired differences `d` (e.g. `x − y`).
///
/// Errors as [`wilcoxon`] does.
pub fn wilcoxon_differences(d: &[f64], options: &WilcoxonOptions) -> Result<WilcoxonResult> {
    if d.is_empty() {
        return Err(EvalError::Empty {
            what: "differences",
        });
    }
    check_finite_f64("differences", d)?;
    let len = d.len();
    let n_zeros = d.iter().filter(|&&v| v == 0.0).count();
    let ranked = rank_nonzero(d);
    let n = ranked.signed.len();
    if n == 0 {
        return Err(EvalError::AllZeroDifferences {
            what: "differences",
            n: len,
        });
    }
    let r_plus: f64 = ranked
        .signed
        .iter()
        .filter(|(_, positive)| *positive)
        .map(|(r, _)| r)
        .sum();
    let r_minus: f64 = ranked
        .signed
        .iter()
        .filter(|(_, positive)| !*positive)
        .map(|(r, _)| r)
        .sum();
    let has_ties = ranked.tie_sizes.iter().any(|&t| t > 1);

    let method = match options.method {
        WilcoxonMethod::Exact => WilcoxonMethodUsed::Exact,
        WilcoxonMethod::Asymptotic => WilcoxonMethodUsed::Asymptotic,
        WilcoxonMethod::Permutation => WilcoxonMethodUsed::Permutation,
        WilcoxonMethod::Auto if len > 50 => WilcoxonMethodUsed::Asymptotic,
        WilcoxonMethod::Auto if !has_ties && n_zeros == 0 => WilcoxonMethodUsed::Exact,
        WilcoxonMethod::Auto if len <= 13 => WilcoxonMethodUsed::Permutation,
        WilcoxonMethod::Auto => WilcoxonMethodUsed::Asymptotic,
    };
    if method != WilcoxonMethodUsed::Asymptotic && n > MAX_EXACT_N {
        return Err(EvalError::InvalidArgument {
            what: "method",
            message: format!(
                "the {method:?} distribution is limited to {MAX_EXACT_N} non-zero differences, \
                 found {n}; use the asymptotic method"
            ),
        });
    }

    let alternative = options.alternative;
    let mut z = None;
    let p_value = match method {
        WilcoxonMethodUsed::Exact => exact_p(n, r_plus, alternative),
        WilcoxonMethodUsed::Permutation => permutation_p(&ranked.signed, r_plus, alternative),
        WilcoxonMethodUsed::Asymptotic => {
            let (p, zz) = asymptotic_p(
                n,
                &ranked.tie_sizes,
                r_plus,
                alternative,
                options.correction,
            );
            z = Some(zz);
            p
        }
    };
    let statistic = match alternative {
        Alternative::TwoSided => r_plus.min(r_minus),
        Alternative::Greater | Alternative::Less => r_plus,
    };
    Ok(WilcoxonResult {
        statistic,
        p_value,
        r_plus,
        r_minus,
        n,
        n_zeros,
        has_ties,
        method,
        z,
    })
}

/// Ranks of the non-zero |d|: `(average rank, d > 0)` per difference, and the tie-group sizes.
struct Ranked {
    signed: Vec<(f64, bool)>,
    tie_sizes: Vec<usize>,
}

fn rank_nonzero(d: &[f64]) -> Ranked {
    let mut abs: Vec<(f64, bool)> = d
        .iter()
        .filter(|&&v| v != 0.0)
        .map(|&v| (v.abs(), v > 0.0))
        .collect();
    abs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut signed = Vec::with_capacity(abs.len());
    let mut tie_sizes = Vec::new();
    let mut start = 0;
    while start < abs.len() {
        let mut end = start + 1;
        while end < abs.len() && abs[end].0 == abs[start].0 {
            end += 1;
        }
        // Ranks start+1 ..= end share their average, a multiple of 1/2 (exact in f64).
        let rank = (start + 1 + end) as f64 / 2.0;
        signed.extend(
            abs[start..end]
                .iter()
                .map(|&(_, positive)| (rank, positive)),
        );
        tie_sizes.push(end - start);
        start = end;
    }
    Ranked { signed, tie_sizes }
}

/// Probability mass of W+ = 0 ..= n(n+1)/2 for n untied ranks, built as SciPy's
/// `_get_wilcoxon_distr` does (halving at each added rank, so values are exact dyadic fractions).
pub(crate) fn exact_pmf(n: usize) -> Vec<f64> {
    let mut c = vec![1.0f64];
    for k in 1..=n {
        let mut next = vec![0.0f64; k * (k + 1) / 2 + 1];
        let m = c.len();
        let shift = next.len() - m;
        for (i, &v) in c.iter().enumerate() {
            next[i] += v * 0.5;
            next[i + shift] += v * 0.5;
        }
        c = next;
    }
    c
}

/// Exact p-value, with SciPy's evaluation of each tail (the short tail summed directly, the long
/// one as a complement) and its rounding of a non-integral statistic.
fn exact_p(n: usize, r_plus: f64, alternative: Alternative) -> f64 {
    let pmf = exact_pmf(n);
    let mean = (n * (n + 1)) as f64 / 4.0;
    // sum of pmf[..=k] and of pmf[k..], with out-of-range k clamped as numpy slicing does.
    let head = |k: i64| -> f64 {
        if k < 0 {
            0.0
        } else {
            pmf[..(k as usize + 1).min(pmf.len())].iter().sum()
        }
    };
    let tail = |k: i64| -> f64 {
        let k = k.max(0) as usize;
        if k >= pmf.len() {
            0.0
        } else {
            pmf[k..].iter().sum()
        }
    };
    let cdf = |k: i64| {
        if k as f64 <= mean {
            head(k)
        } else {
            1.0 - tail(k + 1)
        }
    };
    let sf = |k: i64| {
        if k as f64 <= mean {
            tail(k)
        } else {
            1.0 - head(k - 1)
        }
    };
    let lower = r_plus.ceil() as i64;
    let upper = r_plus.floor() as i64;
    match alternative {
        Alternative::Less => cdf(lower),
        Alternative::Greater => sf(upper),
        Alternative::TwoSided => (2.0 * sf(upper).min(cdf(lower))).clamp(0.0, 1.0),
    }
}

/// Exhaustive sign-flip p-value of W+ given the observed (possibly tied) ranks.
fn permutation_p(signed: &[(f64, bool)], r_plus: f64, alternative: Alternative) -> f64 {
    // Doubled ranks are integers; W+ doubled ranges over 0 ..= Σ 2·rank.
    let doubled: Vec<usize> = signed.iter().map(|&(r, _)| (2.0 * r) as usize).collect();
    let max: usize = doubled.iter().sum();
    let mut pmf = vec![0.0f64; max + 1];
    pmf[0] = 1.0;
    let mut reach = 0;
    for &r in &doubled {
        for s in (0..=reach).rev() {
            let v = pmf[s];
            if v != 0.0 {
                pmf[s] = v * 0.5;
                pmf[s + r] += v * 0.5;
            }
        }
        reach += r;
    }
    // permutation_test's tolerance for "equal" null values.
    let gamma = (100.0 * f64::EPSILON * r_plus).abs();
    let p_less = || {
        let hi = (2.0 * (r_plus + gamma)).floor();
        if hi < 0.0 {
            0.0
        } else {
            pmf[..(hi as usize + 1).min(pmf.len())].iter().sum::<f64>()
        }
    };
    let p_greater = || {
        let lo = (2.0 * (r_plus - gamma)).ceil().max(0.0) as usize;
        if lo >= pmf.len() {
            0.0
        } else {
            pmf[lo..].iter().sum::<f64>()
        }
    };
    match alternative {
        Alternative::Less => p_less().clamp(0.0, 1.0),
        Alternative::Greater => p_greater().clamp(0.0, 1.0),
        Alternative::TwoSided => (2.0 * p_less().min(p_greater())).clamp(0.0, 1.0),
    }
}

/// Standard normal survival function, 1 − Φ(z), as `Q(1/2, z²/2) / 2` for z ≥ 0.
///
/// The regularised upper incomplete gamma function is used rather than statrs' `erfc`, whose
/// rational approximations carry ~1e-10 relative error for arguments above 0.5 (their offsets are
/// rounded to ten digits); `Q(1/2, ·)` is accurate to ~1e-15, matching SciPy's `ndtr`.
fn normal_sf(z: f64) -> f64 {
    let x = 0.5 * z * z;
    let q = if x == 0.0 {
        1.0
    } else {
        // x > 0 here; the only error left is x = ∞ (|z| beyond 1e154), where the tail is 0.
        checked_gamma_ur(0.5, x).unwrap_or(0.0)
    };
    if z >= 0.0 { 0.5 * q } else { 1.0 - 0.5 * q }
}

/// Normal-approximation p-value and z (SciPy's sign convention for two-sided: −|z|).
fn asymptotic_p(
    n: usize,
    tie_sizes: &[usize],
    r_plus: f64,
    alternative: Alternative,
    correction: bool,
) -> (f64, f64) {
    let nf = n as f64;
    let mean = nf * (nf + 1.0) * 0.25;
    let tie_correction: f64 = tie_sizes
        .iter()
        .map(|&t| {
            let t = t as f64;
            t * t * t - t
        })
        .sum();
    let se = ((nf * (nf + 1.0) * (2.0 * nf + 1.0) - tie_correction / 2.0) / 24.0).sqrt();
    let mut z = (r_plus - mean) / se;
    if correction {
        let sign = match alternative {
            Alternative::Greater => 1.0,
            Alternative::Less => -1.0,
            // numpy.sign: 0 at 0.
            Alternative::TwoSided if z > 0.0 => 1.0,
            Alternative::TwoSided if z < 0.0 => -1.0,
            Alternative::TwoSided => 0.0,
        };
        z -= sign * 0.5 / se;
    }
    match alternative {
        Alternative::Less => (normal_sf(-z), z),
        Alternative::Greater => (normal_sf(z), z),
        Alternative::TwoSided => (2.0 * normal_sf(z.abs()), -z.abs()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn opts(alternative: Alternative, method: WilcoxonMethod) -> WilcoxonOptions {
        WilcoxonOptions {
            alternative,
            method,
            correction: false,
        }
    }

    #[test]
    fn normal_sf_known_values() {
        assert_eq!(normal_sf(0.0), 0.5);
        // 1 − Φ(1.959963984540054) = 0.025; Φ(−1) = 0.15865525393145707.
        assert!((normal_sf(1.959_963_984_540_054) - 0.025).abs() < 1e-15);
        assert!((normal_sf(1.0) - 0.158_655_253_931_457_07).abs() < 1e-15);
        assert!((normal_sf(-1.0) - 0.841_344_746_068_542_9).abs() < 1e-15);
        assert!((normal_sf(6.0) / 9.865_876_450_376_946e-10 - 1.0).abs() < 1e-12);
        assert_eq!(normal_sf(40.0), 0.0);
        assert_eq!(normal_sf(-40.0), 1.0);
    }

    #[test]
    fn five_users_all_favouring_one_model() {
        let d = [0.04, 0.07, 0.01, 0.05, 0.02];
        let g = wilcoxon_differences(&d, &opts(Alternative::Greater, WilcoxonMethod::Auto))
            .expect("defined");
        assert_eq!(g.p_value, 0.03125);
        assert_eq!(g.statistic, 15.0);
        assert_eq!(g.method, WilcoxonMethodUsed::Exact);
        assert_eq!(g.n, 5);
        let t = wilcoxon_differences(&d, &WilcoxonOptions::default()).expect("defined");
        assert_eq!(t.p_value, 0.0625);
        assert_eq!(t.statistic, 0.0);
        let l = wilcoxon_differences(&d, &opts(Alternative::Less, WilcoxonMethod::Auto))
            .expect("defined");
        assert_eq!(l.p_value, 1.0);
    }

    #[test]
    fn exact_pmf_sums_to_one_and_is_symmetric() {
        for n in [1, 2, 5, 10, 30] {
            let pmf = exact_pmf(n);
            assert_eq!(pmf.len(), n * (n + 1) / 2 + 1);
            let sum: f64 = pmf.iter().sum();
            assert!((sum - 1.0).abs() < 1e-12);
            for i in 0..pmf.len() {
                assert_eq!(pmf[i], pmf[pmf.len() - 1 - i]);
            }
        }
        // n = 3: W+ ∈ {0, 1, 2, 3, 3, 4, 5, 6}.
        assert_eq!(
            exact_pmf(3),
            vec![0.125, 0.125, 0.125, 0.25, 0.125, 0.125, 0.125]
        );
    }

    #[test]
    fn permutation_equals_exact_without_ties() {
        let d = [1.5, -0.3, 2.2, 0.7, -1.1, 3.4, 0.2, -2.9];
        for alternative in [
            Alternative::TwoSided,
            Alternative::Greater,
            Alternative::Less,
        ] {
            let e = wilcoxon_differences(&d, &opts(alternative, WilcoxonMethod::Exact))
                .expect("defined");
            let p = wilcoxon_differences(&d, &opts(alternative, WilcoxonMethod::Permutation))
                .expect("defined");
            assert!((e.p_value - p.p_value).abs() < 1e-15);
        }
    }

    #[test]
    fn permutation_matches_brute_force_enumeration_with_ties() {
        let d = [2.0, -1.0, 3.0, 2.0, 4.0, -2.0, 5.0, 1.0, 3.0];
        let ranked = rank_nonzero(&d);
        let observed: f64 = ranked.signed.iter().filter(|s| s.1).map(|s| s.0).sum();
        let m = ranked.signed.len();
        let (mut le, mut ge) = (0u32, 0u32);
        for mask in 0u32..(1 << m) {
            let w: f64 = (0..m)
                .filter(|i| mask & (1 << i) != 0)
                .map(|i| ranked.signed[i].0)
                .sum();
            le += u32::from(w <= observed);
            ge += u32::from(w >= observed);
        }
        let total = f64::from(1u32 << m);
        let run = |alternative| {
            wilcoxon_differences(&d, &opts(alternative, WilcoxonMethod::Permutation))
                .expect("defined")
                .p_value
        };
        assert_eq!(run(Alternative::Less), f64::from(le) / total);
        assert_eq!(run(Alternative::Greater), f64::from(ge) / total);
        let two = (2.0 * f64::from(le.min(ge)) / total).min(1.0);
        assert_eq!(run(Alternative::TwoSided), two);
    }

    #[test]
    fn auto_rule_follows_scipy() {
        let auto = WilcoxonOptions::default();
        let untied: Vec<f64> = (1..=50).map(|i| i as f64 * 0.5 - 12.3).collect();
        let r = wilcoxon_differences(&untied, &auto).expect("defined");
        assert_eq!(r.method, WilcoxonMethodUsed::Exact);
        let untied51: Vec<f64> = (1..=51).map(|i| i as f64 * 0.5 - 12.3).collect();
        let r = wilcoxon_differences(&untied51, &auto).expect("defined");
        assert_eq!(r.method, WilcoxonMethodUsed::Asymptotic);
        assert!(r.z.is_some());

        let mut tied13: Vec<f64> = (1..=13).map(f64::from).collect();
        tied13[0] = 2.0;
        let r = wilcoxon_differences(&tied13, &auto).expect("defined");
        assert_eq!(r.method, WilcoxonMethodUsed::Permutation);
        assert!(r.has_ties);
        let mut tied14: Vec<f64> = (1..=14).map(f64::from).collect();
        tied14[0] = 2.0;
        let r = wilcoxon_differences(&tied14, &auto).expect("defined");
        assert_eq!(r.method, WilcoxonMethodUsed::Asymptotic);

        // A zero (with 13 values) also forces the permutation test, and is dropped.
        let mut zero13: Vec<f64> = (1..=13).map(f64::from).collect();
        zero13[5] = 0.0;
        let r = wilcoxon_differences(&zero13, &auto).expect("defined");
        assert_eq!(r.method, WilcoxonMethodUsed::Permutation);
        assert_eq!((r.n, r.n_zeros), (12, 1));
    }

    #[test]
    fn ranks_average_ties_and_drop_zeros() {
        let r = rank_nonzero(&[0.0, -1.0, 2.0, 1.0, 0.0, -3.0]);
        assert_eq!(
            r.signed,
            vec![(1.5, false), (1.5, true), (3.0, true), (4.0, false)]
        );
        assert_eq!(r.tie_sizes, vec![2, 1, 1]);
    }

    #[test]
    fn statistic_convention() {
        let d = [1.0, 2.0, -3.0, 4.0];
        let two = wilcoxon_differences(&d, &WilcoxonOptions::default()).expect("defined");
        assert_eq!((two.r_plus, two.r_minus, two.statistic), (7.0, 3.0, 3.0));
        let g = wilcoxon_differences(&d, &opts(Alternative::Greater, WilcoxonMethod::Auto))
            .expect("defined");
        assert_eq!(g.statistic, 7.0);
        let l = wilcoxon_differences(&d, &opts(Alternative::Less, WilcoxonMethod::Auto))
            .expect("defined");
        assert_eq!(l.statistic, 7.0);
        // Swapping x and y mirrors the one-sided p-values.
        let x = [3.0, 5.0, 1.0, 9.0];
        let y = [2.0, 3.0, 4.0, 5.0];
        let a =
            wilcoxon(&x, &y, &opts(Alternative::Greater, WilcoxonMethod::Auto)).expect("defined");
        let b = wilcoxon(&y, &x, &opts(Alternative::Less, WilcoxonMethod::Auto)).expect("defined");
        assert_eq!(a.p_value, b.p_value);
    }

    #[test]
    fn rejects_bad_input() {
        let o = WilcoxonOptions::default();
        assert!(matches!(
            wilcoxon(&[1.0], &[1.0, 2.0], &o),
            Err(EvalError::LengthMismatch { .. })
        ));
        assert!(matches!(
            wilcoxon_differences(&[], &o),
            Err(EvalError::Empty { .. })
        ));
        assert!(matches!(
            wilcoxon(&[1.0, 2.0], &[1.0, 2.0], &o),
            Err(EvalError::AllZeroDifferences { n: 2, .. })
        ));
        assert!(matches!(
            wilcoxon(&[1.0, f64::NAN], &[0.0, 0.0], &o),
            Err(EvalError::NonFinite {
                what: "x",
                index: 1,
                ..
            })
        ));
        let big: Vec<f64> = (1..=1001).map(f64::from).collect();
        assert!(matches!(
            wilcoxon_differences(&big, &opts(Alternative::TwoSided, WilcoxonMethod::Exact)),
            Err(EvalError::InvalidArgument { .. })
        ));
        assert!(
            wilcoxon_differences(&big, &o).is_ok(),
            "auto goes asymptotic for large n"
        );
    }
}
