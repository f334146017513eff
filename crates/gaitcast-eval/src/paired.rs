//! Two models compared over users: their user-level values paired by user, the signed-rank test
//! of a declared comparison in its declared direction, and Holm's adjustment over the declared
//! family. The quickstart's headline (`gaitcast-runner`) and the report (`gaitcast-report`) both
//! test the declared comparisons through [`declared_test`] and [`holm_declared`], so the number
//! printed at the end of a run is the one the report shows.
//!
//! The user is the unit of inference: a value here is one per (model, user), the user's seeds or
//! runs already averaged by the caller (how it averages is the caller's: the report refuses a
//! repeated seed, the headline does not read seeds).
//!
//! ```
//! use std::collections::BTreeMap;
//! use gaitcast_eval::{Alternative, declared_test, holm_declared};
//!
//! let tcn = [0.96, 0.97, 0.95, 0.98, 0.93];
//! let rf = [0.92, 0.90, 0.94, 0.93, 0.91];
//! let users: Vec<String> = (0..5).map(|u| format!("u{u}")).collect();
//! let mut values = BTreeMap::new();
//! for (u, (t, r)) in users.iter().zip(tcn.iter().zip(&rf)) {
//!     values.insert(("tcn", u.as_str()), *t);
//!     values.insert(("rf", u.as_str()), *r);
//! }
//! let t = declared_test(&values, &users, "tcn", "rf", Alternative::Greater);
//! assert_eq!(t.paired.len(), 5);
//! let p = t.result.as_ref().map(|r| r.p_value).ok();
//! assert_eq!(p, Some(0.03125));
//! // A comparison that could not be tested still counts in the family, as p = 1.
//! assert_eq!(holm_declared(&[p, None])?, [0.0625, 1.0]);
//! # Ok::<(), gaitcast_eval::EvalError>(())
//! ```

use std::collections::BTreeMap;

use crate::error::{EvalError, Result};
use crate::multitest::holm;
use crate::wilcoxon::{Alternative, WilcoxonOptions, WilcoxonResult, wilcoxon};

/// What a non-finite value does to its user's mean ([`user_level`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NonFinite {
    /// Left out: the user's mean is over its finite values (none when it has none).
    Skip,
    /// The user has no mean.
    Void,
}

/// The one user-level statistic: `(group, user, value)` rows (a user's seeds, orderings or
/// runs) become `group → user → mean`. A user's runs share the user's data, so they are not
/// independent: every mean, interval and test over users starts from this value, once per user.
pub fn user_level<K: Ord + Clone, U: Ord + Clone>(
    rows: impl IntoIterator<Item = (K, U, f64)>,
    non_finite: NonFinite,
) -> BTreeMap<K, BTreeMap<U, f64>> {
    let mut sums: BTreeMap<K, BTreeMap<U, (f64, usize, bool)>> = BTreeMap::new();
    for (group, user, v) in rows {
        if !v.is_finite() && non_finite == NonFinite::Skip {
            continue;
        }
        let cell = sums
            .entry(group)
            .or_default()
            .entry(user)
            .or_insert((0.0, 0, false));
        if v.is_finite() {
            cell.0 += v;
            cell.1 += 1;
        } else {
            cell.2 = true;
        }
    }
    sums.into_iter()
        .map(|(k, users)| {
            let means = users
                .into_iter()
                .filter(|(_, (_, n, bad))| *n > 0 && !(*bad && non_finite == NonFinite::Void))
                .map(|(u, (s, n, _))| (u, s / n as f64))
                .collect();
            (k, means)
        })
        .collect()
}

/// [`user_level`] with non-finite values left out, users by name.
pub fn user_means<K: Ord + Clone>(
    rows: impl IntoIterator<Item = (K, String, f64)>,
) -> BTreeMap<K, BTreeMap<String, f64>> {
    user_level(rows, NonFinite::Skip)
}

/// Two models' values over the users both have one for, in the order of the users given.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Paired {
    pub users: Vec<String>,
    /// The first model's value of each user.
    pub x: Vec<f64>,
    /// The second model's value of each user.
    pub y: Vec<f64>,
}

impl Paired {
    /// The number of users paired.
    pub fn len(&self) -> usize {
        self.users.len()
    }

    pub fn is_empty(&self) -> bool {
        self.users.is_empty()
    }

    /// The mean over users of `x − y`; `None` when no user is paired.
    pub fn mean_difference(&self) -> Option<f64> {
        (!self.is_empty()).then(|| {
            self.x.iter().zip(&self.y).map(|(a, b)| a - b).sum::<f64>() / self.len() as f64
        })
    }

    /// How many users the first model scored strictly higher.
    pub fn x_higher(&self) -> usize {
        self.x.iter().zip(&self.y).filter(|(a, b)| a > b).count()
    }
}

/// The users of `users` (in that order) that both `a` and `b` have a value for in `values`,
/// keyed `(model, user)`. A user only one of them scored is left out: a paired test needs both.
pub fn paired_by_user(
    values: &BTreeMap<(&str, &str), f64>,
    users: &[String],
    a: &str,
    b: &str,
) -> Paired {
    let mut out = Paired::default();
    for u in users {
        if let (Some(x), Some(y)) = (values.get(&(a, u.as_str())), values.get(&(b, u.as_str()))) {
            out.users.push(u.clone());
            out.x.push(*x);
            out.y.push(*y);
        }
    }
    out
}

/// A declared comparison's users and its test.
#[derive(Debug, Clone, PartialEq)]
pub struct PairedTest {
    pub paired: Paired,
    /// The signed-rank test of `model − against` in the declared direction (SciPy's defaults
    /// otherwise); [`EvalError::NoPairs`] when no user has both values, or the test's own error
    /// (e.g. every difference zero).
    pub result: Result<WilcoxonResult>,
}

/// The declared comparison `model` against `against` over users: the users of `users` first, in
/// their order, then any other user that has a value in `values` (in key order), paired by user
/// ([`paired_by_user`]) and tested with the Wilcoxon signed-rank test in direction
/// `alternative`.
pub fn declared_test(
    values: &BTreeMap<(&str, &str), f64>,
    users: &[String],
    model: &str,
    against: &str,
    alternative: Alternative,
) -> PairedTest {
    // A metric other than the one `users` was gathered from may score users that one lacks.
    let mut all: Vec<String> = users.to_vec();
    for (_, u) in values.keys() {
        if !all.iter().any(|x| x == u) {
            all.push((*u).to_owned());
        }
    }
    let paired = paired_by_user(values, &all, model, against);
    let result = if paired.is_empty() {
        Err(EvalError::NoPairs {
            a: model.to_owned(),
            b: against.to_owned(),
        })
    } else {
        wilcoxon(
            &paired.x,
            &paired.y,
            &WilcoxonOptions {
                alternative,
                ..Default::default()
            },
        )
    };
    PairedTest { paired, result }
}

/// Holm-adjusted p-values of a declared family, in its order; `None` is a test that could not be
/// computed and counts as p = 1, so that a missing result never makes the others look stronger.
///
/// Errors as [`holm`] does, when a p-value is not a probability.
pub fn holm_declared(p: &[Option<f64>]) -> Result<Vec<f64>> {
    let family: Vec<f64> = p.iter().map(|p| p.unwrap_or(1.0)).collect();
    holm(&family)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `(model, user) -> value` from a list.
    fn values<'a>(rows: &[(&'a str, &'a str, f64)]) -> BTreeMap<(&'a str, &'a str), f64> {
        rows.iter().map(|&(m, u, v)| ((m, u), v)).collect()
    }

    fn names(users: &[&str]) -> Vec<String> {
        users.iter().map(|u| (*u).to_owned()).collect()
    }

    #[test]
    fn user_means_average_each_users_runs_within_a_group_and_skip_nan() {
        let m = user_means([
            ("a", "u1".to_owned(), 0.8),
            ("a", "u1".to_owned(), 0.9),
            ("a", "u2".to_owned(), f64::NAN),
            ("a", "u2".to_owned(), 0.7),
            ("b", "u1".to_owned(), 0.5),
        ]);
        assert!((m["a"]["u1"] - 0.85).abs() < 1e-12);
        assert_eq!(m["a"]["u2"], 0.7);
        assert_eq!(m["b"].len(), 1);
    }

    #[test]
    fn a_void_user_has_no_mean_and_a_skipped_value_is_left_out() {
        let rows = [
            ("a", "u1", 0.8),
            ("a", "u1", f64::NAN),
            ("a", "u2", 0.6),
            ("a", "u2", 0.7),
        ];
        let void = user_level(rows, NonFinite::Void);
        assert!(!void["a"].contains_key("u1"));
        assert!((void["a"]["u2"] - 0.65).abs() < 1e-12);
        let skip = user_level(rows, NonFinite::Skip);
        assert_eq!(skip["a"]["u1"], 0.8);
        assert!(user_level([("b", "u1", f64::NAN)], NonFinite::Skip).is_empty());
    }

    #[test]
    fn pairs_keep_the_users_both_models_have_in_user_order() {
        let v = values(&[
            ("a", "u1", 0.9),
            ("b", "u1", 0.8),
            ("a", "u2", 0.7),
            ("b", "u3", 0.6),
            ("a", "u4", 0.5),
            ("b", "u4", 0.4),
        ]);
        let p = paired_by_user(&v, &names(&["u4", "u1", "u2", "u3"]), "a", "b");
        assert_eq!(p.users, ["u4", "u1"]);
        assert_eq!((p.x, p.y), (vec![0.5, 0.9], vec![0.4, 0.8]));
    }

    #[test]
    fn a_declared_test_drops_one_sided_users_and_keeps_its_direction() {
        // Six users where `a` is higher; u6 only `a` scored, u7 only `b`, and u7 and u8 are not
        // in the user list: u8 is paired all the same (after the listed users), u6 and u7 not.
        let mut rows = Vec::new();
        let users = ["u1", "u2", "u3", "u4", "u5"];
        for (i, u) in users.iter().enumerate() {
            rows.push(("a", *u, 0.90 + 0.01 * i as f64));
            rows.push(("b", *u, 0.80 + 0.015 * i as f64));
        }
        rows.extend([
            ("a", "u6", 0.99),
            ("b", "u7", 0.10),
            ("a", "u8", 0.70),
            ("b", "u8", 0.65),
        ]);
        let v = values(&rows);
        let mut listed = names(&users);
        listed.push("u6".into());
        let greater = declared_test(&v, &listed, "a", "b", Alternative::Greater);
        assert_eq!(greater.paired.users, ["u1", "u2", "u3", "u4", "u5", "u8"]);
        assert_eq!(greater.paired.x_higher(), 6);
        let g = greater.result.expect("tested");
        // All six differences positive and distinct: W+ = 21, exact p = 1/64.
        assert_eq!((g.n, g.statistic, g.p_value), (6, 21.0, 1.0 / 64.0));
        // The other direction, on the same pairs: p = 1 (no pattern has W+ ≤ 21 less often).
        let less = declared_test(&v, &listed, "a", "b", Alternative::Less);
        assert_eq!(less.paired, greater.paired);
        assert_eq!(less.result.expect("tested").p_value, 1.0);
        // Swapping the models swaps the sides.
        let swapped = declared_test(&v, &listed, "b", "a", Alternative::Greater);
        assert_eq!(swapped.paired.x, greater.paired.y);
        assert_eq!(swapped.result.expect("tested").p_value, 1.0);
        let mean = greater.paired.mean_difference().expect("pairs");
        assert!(mean > 0.0, "{mean}");
    }

    #[test]
    fn no_common_user_is_an_error_naming_both_models() {
        let v = values(&[("tcn", "u1", 0.9), ("rf", "u2", 0.8)]);
        let t = declared_test(&v, &names(&["u1", "u2"]), "tcn", "rf", Alternative::Greater);
        assert!(t.paired.is_empty());
        assert_eq!(t.paired.mean_difference(), None);
        let err = t.result.expect_err("nothing to pair");
        assert_eq!(err.to_string(), "no user has both a tcn and a rf value");
        assert!(matches!(err, EvalError::NoPairs { .. }));
    }

    #[test]
    fn holm_over_the_declared_family_counts_a_missing_test_as_one() {
        assert_eq!(
            holm_declared(&[Some(0.01), None, Some(0.04)]),
            holm(&[0.01, 1.0, 0.04])
        );
        assert_eq!(holm_declared(&[Some(0.01), None]), Ok(vec![0.02, 1.0]));
        assert!(holm_declared(&[Some(1.5)]).is_err());
    }
}
