//! The view model's statistics, apart from its shaping: user-level values (each user's seeds
//! or runs averaged first, the user being the unit of inference) and means with their 95 %
//! Student-t interval. Pairing two models' users and the declared tests are
//! [`gaitcast_eval::paired`]'s, shared with the quickstart's headline.

use std::collections::BTreeMap;

use gaitcast_eval::mean_ci;

use super::{LEVEL, push_unique};
use crate::error::{ReportError, Result};
use crate::input::{DayRun, UserScore};

/// One day of one series of the self-labelling plot, over users.
pub(crate) struct DayPoint {
    /// The arm, or `<model> <arm>` when several models took part.
    pub(crate) series: String,
    pub(crate) arm: String,
    pub(crate) day: i64,
    /// Mean over users of each user's mean over its runs.
    pub(crate) mean: f64,
    /// 95 % Student-t interval over users, as computed (it may leave [0, 1]).
    pub(crate) ci: Option<(f64, f64)>,
    pub(crate) n_users: usize,
    /// Every run's value, drawn as dots.
    pub(crate) runs: Vec<f64>,
}

/// Per (model, user): the values of each seed, in seed order. `what` names the input list.
pub(super) type PerSeed<'a> = BTreeMap<(&'a str, &'a str), BTreeMap<Option<u64>, f64>>;

pub(super) fn per_seed<'a>(
    rows: impl Iterator<Item = (&'a str, &'a str, Option<u64>, f64)>,
    what: &str,
) -> Result<PerSeed<'a>> {
    let mut out: PerSeed<'a> = BTreeMap::new();
    for (model, user, seed, value) in rows {
        if out
            .entry((model, user))
            .or_default()
            .insert(seed, value)
            .is_some()
        {
            return Err(ReportError::invalid(
                what.to_owned(),
                format!(
                    "model {model:?} has two scores for user {user:?} and seed {seed:?}; \
                     aggregate repeated runs before rendering"
                ),
            ));
        }
    }
    Ok(out)
}

/// [`per_seed`] of a page's per-user AUROC (`user_auroc` of the experiment, comparison and sweep
/// pages alike).
pub(super) fn auroc_per_seed(scores: &[UserScore]) -> Result<PerSeed<'_>> {
    per_seed(
        scores
            .iter()
            .map(|s| (s.model.as_str(), s.user.as_str(), s.seed, s.auroc)),
        "user_auroc",
    )
}

/// The user-level value of each (model, user): the mean over its seeds. Seeds of one user share
/// the user's data, so they are not independent: every mean, interval and test over users uses
/// this value once per user. A user with a non-finite seed value has none.
pub(super) fn seed_means<'a>(per: &PerSeed<'a>) -> BTreeMap<(&'a str, &'a str), f64> {
    let rows = per
        .iter()
        .flat_map(|((model, user), seeds)| seeds.values().map(move |v| (*model, *user, *v)));
    gaitcast_eval::user_level(rows, gaitcast_eval::NonFinite::Void)
        .into_iter()
        .flat_map(|(model, users)| users.into_iter().map(move |(user, v)| ((model, user), v)))
        .collect()
}

/// The self-labelling days over users: per series and day, each user's runs (orderings, seeds)
/// averaged first, then the mean and 95 % t-interval over users.
pub(super) fn day_points(days: &[DayRun]) -> Vec<DayPoint> {
    let mut models: Vec<&str> = Vec::new();
    for d in days {
        if !models.contains(&d.model.as_str()) {
            models.push(&d.model);
        }
    }
    let series_of = |d: &DayRun| {
        if models.len() > 1 {
            format!("{} {}", d.model, d.arm)
        } else {
            d.arm.clone()
        }
    };
    // (series order, day) -> (series, arm, user -> values); series in order of first appearance.
    type Group<'a> = (String, String, BTreeMap<&'a str, Vec<f64>>);
    let mut order: Vec<String> = Vec::new();
    let mut groups: BTreeMap<(usize, i64), Group<'_>> = BTreeMap::new();
    for d in days.iter().filter(|d| d.auroc.is_finite()) {
        let series = series_of(d);
        push_unique(&mut order, &series);
        let rank = order.iter().position(|s| *s == series).unwrap_or(0);
        groups
            .entry((rank, d.day))
            .or_insert_with(|| (series, d.arm.clone(), BTreeMap::new()))
            .2
            .entry(d.user.as_str())
            .or_default()
            .push(d.auroc);
    }
    groups
        .into_iter()
        .map(|((_, day), (series, arm, users))| {
            let per_user: Vec<f64> = users
                .values()
                .map(|v| v.iter().sum::<f64>() / v.len() as f64)
                .collect();
            let ci = gaitcast_eval::logit_mean_ci(&per_user, LEVEL).ok();
            DayPoint {
                series,
                arm,
                day,
                mean: per_user.iter().sum::<f64>() / per_user.len() as f64,
                ci: ci.map(|c| (c.lower, c.upper)),
                n_users: per_user.len(),
                runs: users.values().flatten().copied().collect(),
            }
        })
        .collect()
}

/// Mean and 95 % interval over `values` as text, each number written by `fmt`.
pub(super) fn mean_and_ci(values: &[f64], fmt: impl Fn(f64) -> String) -> (String, String) {
    ci_text(mean_ci(values, LEVEL), values, fmt)
}

/// [`mean_and_ci`] for proportions (AUROC, accuracy per user): the logit interval
/// ([`gaitcast_eval::logit_mean_ci`]), which stays inside (0, 1).
pub(super) fn proportion_mean_and_ci(
    values: &[f64],
    fmt: impl Fn(f64) -> String,
) -> (String, String) {
    ci_text(gaitcast_eval::logit_mean_ci(values, LEVEL), values, fmt)
}

/// [`mean_and_ci`] for shares that may be exactly 0 or 1 ([`gaitcast_eval::share_mean_ci`]).
pub(super) fn share_mean_and_ci(values: &[f64], fmt: impl Fn(f64) -> String) -> (String, String) {
    ci_text(gaitcast_eval::share_mean_ci(values, LEVEL), values, fmt)
}

fn ci_text(
    ci: gaitcast_eval::Result<gaitcast_eval::MeanCi>,
    values: &[f64],
    fmt: impl Fn(f64) -> String,
) -> (String, String) {
    match ci {
        Ok(ci) => (
            fmt(ci.mean),
            format!("[{}, {}]", fmt(ci.lower), fmt(ci.upper)),
        ),
        Err(_) if values.len() == 1 => (fmt(values[0]), "\u{2014}".to_owned()),
        Err(_) => ("\u{2014}".to_owned(), "\u{2014}".to_owned()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(arm: &str, day: i64, user: &str, auroc: f64) -> DayRun {
        DayRun {
            model: "tcn".into(),
            arm: arm.into(),
            day,
            user: user.into(),
            ordering: None,
            seed: None,
            auroc,
            n_classes: None,
        }
    }

    #[test]
    fn seeds_of_a_user_are_averaged_once_and_a_repeat_is_refused() {
        let rows = [
            ("tcn", "u1", Some(0), 0.90),
            ("tcn", "u1", Some(1), 0.94),
            ("tcn", "u2", Some(0), 0.80),
            ("tcn", "u3", Some(0), f64::NAN),
        ];
        let per = per_seed(rows.into_iter(), "user_auroc").expect("distinct");
        let means = seed_means(&per);
        assert!((means[&("tcn", "u1")] - 0.92).abs() < 1e-12);
        assert_eq!(means[&("tcn", "u2")], 0.80);
        // A user with a non-finite seed value has no user-level value.
        assert!(!means.contains_key(&("tcn", "u3")));
        let twice = [("tcn", "u1", Some(0), 0.9), ("tcn", "u1", Some(0), 0.8)];
        let err = per_seed(twice.into_iter(), "user_auroc").expect_err("duplicate");
        assert!(err.to_string().contains("two scores"), "{err}");
    }

    #[test]
    fn day_points_average_each_users_runs_first() {
        // u1 has three runs, u2 one: the mean is over the two users, not the four runs.
        let days = [
            run("self-label", 1, "u1", 0.90),
            run("self-label", 1, "u1", 0.90),
            run("self-label", 1, "u1", 0.90),
            run("self-label", 1, "u2", 0.70),
            run("self-label", 1, "u2", f64::NAN),
            run("ground-truth", 0, "u1", 0.95),
        ];
        let points = day_points(&days);
        assert_eq!(points.len(), 2);
        let p = &points[0];
        assert_eq!((p.series.as_str(), p.day), ("self-label", 1));
        assert!((p.mean - 0.80).abs() < 1e-12, "{}", p.mean);
        assert_eq!(p.n_users, 2);
        assert_eq!(p.runs.len(), 4, "the NaN run is not drawn");
        assert!(p.ci.is_some_and(|(lo, hi)| lo < 0.80 && hi > 0.80));
        // One user: a mean, no interval.
        assert_eq!(points[1].n_users, 1);
        assert_eq!(points[1].ci, None);
    }

    #[test]
    fn mean_and_ci_text() {
        let f = |v: f64| format!("{v:.2}");
        let (mean, ci) = mean_and_ci(&[0.8, 0.9, 1.0], f);
        assert_eq!(mean, "0.90");
        assert!(ci.starts_with('[') && ci.ends_with(']'), "{ci}");
        assert_eq!(mean_and_ci(&[0.5], f), ("0.50".into(), "\u{2014}".into()));
        assert_eq!(mean_and_ci(&[], f), ("\u{2014}".into(), "\u{2014}".into()));
    }
}
