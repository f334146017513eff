//! The declared tests of the self-labelling days (`days-tests:` in the spec), computed over
//! users from the days' rows: each user's orderings and seeds averaged first, then per test the
//! exact Wilcoxon signed-rank test over the users that have both sides
//! ([`gaitcast_eval::declared_test`]), Holm over the `improves` family, and for `versus` the
//! Hodges–Lehmann estimate of the paired difference with its exact 95 % interval against the
//! declared margin.

use std::collections::BTreeMap;

use gaitcast_eval::{Alternative, declared_test, hodges_lehmann, holm_declared};
use gaitcast_report::{DayRun, DaysTestResult};
use gaitcast_spec::days_tests::DaysTests;

/// The level of every Hodges–Lehmann interval.
pub const HL_LEVEL: f64 = 0.95;

/// `(model, arm, day) → user → mean AUROC over the user's orderings and seeds`.
type UserMeans = BTreeMap<(String, String, i64), BTreeMap<String, f64>>;

fn day_means(runs: &[DayRun]) -> UserMeans {
    gaitcast_eval::user_means(runs.iter().map(|r| {
        (
            (r.model.clone(), r.arm.clone(), r.day),
            r.user.clone(),
            r.auroc,
        )
    }))
}

/// One test of `a − b` over users; `alternative` its direction.
fn test(
    label: String,
    kind: &str,
    a: Option<&BTreeMap<String, f64>>,
    b: Option<&BTreeMap<String, f64>>,
    alternative: Alternative,
) -> DaysTestResult {
    let empty = BTreeMap::new();
    let (a, b) = (a.unwrap_or(&empty), b.unwrap_or(&empty));
    let mut values: BTreeMap<(&str, &str), f64> = BTreeMap::new();
    for (u, v) in a {
        values.insert(("a", u.as_str()), *v);
    }
    for (u, v) in b {
        values.insert(("b", u.as_str()), *v);
    }
    let users: Vec<String> = a.keys().cloned().collect();
    let t = declared_test(&values, &users, "a", "b", alternative);
    let d: Vec<f64> = t
        .paired
        .x
        .iter()
        .zip(&t.paired.y)
        .map(|(x, y)| x - y)
        .collect();
    let hl = hodges_lehmann(&d, HL_LEVEL).ok();
    DaysTestResult {
        kind: kind.to_string(),
        claim_key: String::new(),
        claim: None,
        label,
        alternative: alternative_name(alternative).to_string(),
        n: t.paired.len(),
        a_higher: t.paired.x_higher(),
        mean_a: mean(&t.paired.x),
        mean_b: mean(&t.paired.y),
        mean_difference: t.paired.mean_difference(),
        hl_estimate: hl.map(|h| h.estimate),
        hl_low: hl.map(|h| h.low),
        hl_high: hl.map(|h| h.high),
        hl_level: hl.map(|h| h.level),
        statistic: t.result.as_ref().ok().map(|r| r.r_plus),
        p: t.result.as_ref().ok().map(|r| r.p_value),
        p_holm: None,
        why_untested: t.result.as_ref().err().map(|e| e.to_string()),
        margin: None,
        verdict: String::new(),
    }
}

fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

fn alternative_name(a: Alternative) -> &'static str {
    match a {
        Alternative::Greater => "greater",
        Alternative::Less => "less",
        Alternative::TwoSided => "two-sided",
    }
}

/// The declared tests on `runs` (one model's or several's days), in declaration order: the
/// `improves` family (Holm-adjusted together, one-sided), then each `versus` day (two-sided,
/// with the equivalence verdict at its margin). With several models, every test is per model.
pub fn days_tests(tests: &DaysTests, runs: &[DayRun]) -> Vec<DaysTestResult> {
    let means = day_means(runs);
    let mut models: Vec<&str> = runs.iter().map(|r| r.model.as_str()).collect();
    models.sort_unstable();
    models.dedup();
    let several = models.len() > 1;
    let mut out = Vec::new();
    for model in models {
        let get =
            |arm: &str, day: usize| means.get(&(model.to_string(), arm.to_string(), day as i64));
        let prefix = if several {
            format!("{model}: ")
        } else {
            String::new()
        };
        let mut family = Vec::new();
        for t in &tests.improves {
            let arm = t.arm.name();
            let mut r = test(
                format!("{prefix}{arm}: day {} > day {}", t.to, t.from),
                "improves",
                get(arm, t.to),
                get(arm, t.from),
                Alternative::Greater,
            );
            r.claim_key = gaitcast_spec::claims::improves_claim(t, tests.alpha);
            family.push(r);
        }
        let adjusted =
            holm_declared(&family.iter().map(|r| r.p).collect::<Vec<_>>()).unwrap_or_default();
        for (r, p) in family.iter_mut().zip(adjusted) {
            r.p_holm = Some(p);
            r.verdict = match r.p {
                None => "not tested".into(),
                Some(_) if p < tests.alpha => format!("shown (Holm p < {})", tests.alpha),
                Some(_) => format!("not shown (Holm p ≥ {})", tests.alpha),
            };
        }
        out.extend(family);
        for t in &tests.versus {
            for &day in &t.days {
                let (a, b) = (t.arm.name(), t.against.name());
                let mut r = test(
                    format!("{prefix}{a} − {b}, day {day}"),
                    "versus",
                    get(a, day),
                    get(b, day),
                    Alternative::TwoSided,
                );
                r.margin = Some(t.margin);
                r.claim_key = gaitcast_spec::claims::versus_claim(t, day);
                // Equivalence needs an interval at the 95 % level: with too few users the exact
                // interval is the whole range at a lower level, which says nothing.
                let within = match (r.hl_low, r.hl_high, r.hl_level) {
                    (Some(lo), Some(hi), Some(level)) if level >= HL_LEVEL - 1e-12 => {
                        Some(lo > -t.margin && hi < t.margin)
                    }
                    _ => None,
                };
                let differs = r.p.map(|p| p < tests.alpha);
                r.verdict = match (within, differs) {
                    (None, Some(true)) => format!("differs (p < {})", tests.alpha),
                    (None, _) if r.n > 0 => {
                        format!("not tested: {} users are too few for a 95 % interval", r.n)
                    }
                    (None, _) => "not tested".into(),
                    (Some(true), _) => format!("equivalent within ±{}", t.margin),
                    (Some(false), Some(true)) => format!("differs (p < {})", tests.alpha),
                    (Some(false), _) => format!(
                        "neither shown to differ nor equivalent within ±{}",
                        t.margin
                    ),
                };
                out.push(r);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use gaitcast_spec::ArmKind;
    use gaitcast_spec::days_tests::{Improves, Versus};

    fn run(arm: &str, day: i64, user: &str, ordering: i64, auroc: f64) -> DayRun {
        DayRun {
            model: "tcn".into(),
            arm: arm.into(),
            day,
            user: user.into(),
            ordering: Some(ordering),
            seed: Some(0),
            auroc,
            n_classes: Some(3),
        }
    }

    fn declared() -> DaysTests {
        DaysTests {
            alpha: 0.05,
            improves: vec![Improves {
                arm: ArmKind::SelfLabel,
                from: 0,
                to: 2,
            }],
            versus: vec![Versus {
                arm: ArmKind::SelfLabel,
                against: ArmKind::GroundTruth,
                days: vec![2],
                margin: 0.01,
            }],
        }
    }

    #[test]
    fn orderings_are_averaged_per_user_before_the_test() {
        // Six users; user u0 has two orderings whose mean (not each) is its value.
        let mut runs = Vec::new();
        for u in 0..6 {
            let user = format!("u{u}");
            runs.push(run("self-label", 0, &user, 0, 0.80));
            runs.push(run("ground-truth", 2, &user, 0, 0.90 + u as f64 * 0.001));
            if u == 0 {
                runs.push(run("self-label", 2, &user, 0, 0.70));
                runs.push(run("self-label", 2, &user, 1, 0.96));
            } else {
                runs.push(run("self-label", 2, &user, 0, 0.85 + u as f64 * 0.002));
            }
        }
        let r = days_tests(&declared(), &runs);
        assert_eq!(r.len(), 2);
        assert_eq!(r[0].n, 6, "one value per user, not per ordering");
        // u0's mean is 0.83 > 0.80: every user improved, p = 1/64 one-sided.
        assert_eq!(r[0].a_higher, 6);
        assert!((r[0].p.expect("p") - 1.0 / 64.0).abs() < 1e-12);
        assert!(r[0].verdict.starts_with("shown"), "{}", r[0].verdict);
        // Self-label is about 0.05 below ground truth on day 2: not equivalent at ±0.01.
        assert!(r[1].hl_high.expect("interval") < -0.01);
        assert!(r[1].verdict.starts_with("differs") || r[1].verdict.starts_with("neither"));
    }

    #[test]
    fn equivalence_is_never_claimed_from_too_few_users() {
        // Two users a hair apart: the exact interval is the whole range at a level of 0.5.
        let mut runs = Vec::new();
        for (u, d) in [("u0", 0.001), ("u1", 0.002)] {
            runs.push(run("ground-truth", 2, u, 0, 0.9));
            runs.push(run("self-label", 2, u, 0, 0.9 - d));
            runs.push(run("self-label", 0, u, 0, 0.8));
        }
        let r = days_tests(&declared(), &runs);
        assert!(r[1].hl_level.expect("level") < 0.95);
        assert!(
            r[1].verdict.starts_with("not tested: 2 users"),
            "{}",
            r[1].verdict
        );
    }

    #[test]
    fn a_test_without_users_is_said_and_counts_as_p_one_in_holm() {
        let runs = vec![run("self-label", 0, "u0", 0, 0.8)];
        let r = days_tests(&declared(), &runs);
        assert_eq!(r[0].n, 0);
        assert_eq!(r[0].verdict, "not tested");
        assert_eq!(r[0].p_holm, Some(1.0));
        assert!(r[0].why_untested.is_some());
    }
}
