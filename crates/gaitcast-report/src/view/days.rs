//! The self-labelling days beyond the plot: the declared tests (`days-tests:`), what each arm
//! added per day (the labels against the truth), and the per-user table with how many users
//! each arm helped.

use std::collections::{BTreeMap, BTreeSet};

use serde::Serialize;

use crate::format::{fixed, p_value};
use crate::input::{DayRun, DaysTestResult, ExperimentData, PseudoLabelDay};

#[derive(Serialize)]
pub(crate) struct TestRow {
    label: String,
    kind: String,
    n: usize,
    a_higher: usize,
    means: String,
    difference: String,
    hl: String,
    p: String,
    p_holm: String,
    margin: String,
    verdict: String,
    /// The claim's status and its dates.
    status: String,
}

#[derive(Serialize)]
pub(crate) struct LabelRow {
    arm: String,
    day: i64,
    users: usize,
    accuracy: String,
    range: String,
    without_truth: String,
    coverage: String,
    /// One line per true class: `truth: SA n · LG n · SD n · unlabelled n`.
    cells: Vec<String>,
}

#[derive(Serialize)]
pub(crate) struct UserRow {
    user: String,
    cells: Vec<String>,
}

#[derive(Serialize)]
pub(crate) struct DaysView {
    tests: Vec<TestRow>,
    labels: Vec<LabelRow>,
    /// `arm day d` per column of the user table.
    columns: Vec<String>,
    users: Vec<UserRow>,
    /// Per arm: `arm: k of n users higher on day last than on day 0`.
    helped: Vec<String>,
}

fn opt(v: Option<f64>, decimals: usize) -> String {
    v.map_or_else(|| "\u{2014}".to_owned(), |v| fixed(v, decimals))
}

fn test_row(t: &DaysTestResult) -> TestRow {
    TestRow {
        label: t.label.clone(),
        kind: t.kind.clone(),
        n: t.n,
        a_higher: t.a_higher,
        means: format!("{} vs {}", opt(t.mean_a, 3), opt(t.mean_b, 3)),
        difference: opt(t.mean_difference, 4),
        hl: match (t.hl_estimate, t.hl_low, t.hl_high) {
            (Some(e), Some(lo), Some(hi)) => {
                format!("{} [{}, {}]", fixed(e, 4), fixed(lo, 4), fixed(hi, 4))
            }
            _ => "\u{2014}".to_owned(),
        },
        p: t.p.map_or_else(
            || t.why_untested.clone().unwrap_or_else(|| "\u{2014}".into()),
            p_value,
        ),
        p_holm: t.p_holm.map_or_else(|| "\u{2014}".into(), p_value),
        margin: t.margin.map_or_else(String::new, |m| format!("±{m}")),
        verdict: t.verdict.clone(),
        status: crate::input::ClaimState::detail_of(t.claim.as_ref()),
    }
}

fn label_row(l: &PseudoLabelDay) -> LabelRow {
    const NAMES: [&str; 4] = ["SA", "LG", "SD", "none"];
    let cells = l
        .counts
        .iter()
        .enumerate()
        .map(|(t, row)| {
            let parts: Vec<String> = row
                .iter()
                .enumerate()
                .map(|(k, n)| {
                    let name = if k == 3 { "unlabelled" } else { NAMES[k] };
                    format!("{name} {n}")
                })
                .collect();
            format!(
                "{}: {}",
                if t == 3 { "no walking label" } else { NAMES[t] },
                parts.join(" · ")
            )
        })
        .collect();
    LabelRow {
        arm: l.arm.clone(),
        day: l.day,
        users: l.users,
        accuracy: opt(l.accuracy, 3),
        range: match (l.accuracy_min, l.accuracy_max) {
            (Some(a), Some(b)) => format!("[{}, {}]", fixed(a, 3), fixed(b, 3)),
            _ => "\u{2014}".into(),
        },
        without_truth: opt(l.without_truth, 3),
        coverage: opt(l.coverage, 3),
        cells,
    }
}

/// Per-user means over orderings and seeds: `(arm, day) → user → mean`.
fn user_means(days: &[DayRun]) -> BTreeMap<(String, i64), BTreeMap<String, f64>> {
    gaitcast_eval::user_means(
        days.iter()
            .map(|r| ((r.arm.clone(), r.day), r.user.clone(), r.auroc)),
    )
}

/// The view, or `None` when the experiment has no days.
pub(crate) fn days_view(data: &ExperimentData) -> Option<DaysView> {
    if data.days.is_empty() {
        return None;
    }
    let means = user_means(&data.days);
    let columns_keys: Vec<(String, i64)> = means.keys().cloned().collect();
    let users: BTreeSet<&String> = means.values().flat_map(|m| m.keys()).collect();
    let rows = users
        .iter()
        .map(|u| UserRow {
            user: (*u).clone(),
            cells: columns_keys
                .iter()
                .map(|k| opt(means.get(k).and_then(|m| m.get(*u)).copied(), 3))
                .collect(),
        })
        .collect();
    let mut helped = Vec::new();
    let arms: BTreeSet<&String> = columns_keys.iter().map(|(a, _)| a).collect();
    for arm in arms {
        let last = columns_keys
            .iter()
            .filter(|(a, _)| a == arm)
            .map(|(_, d)| *d)
            .max()
            .unwrap_or(0);
        let (Some(first), Some(end)) = (
            means.get(&(arm.clone(), 0)),
            means.get(&(arm.clone(), last)),
        ) else {
            continue;
        };
        let both: Vec<(&f64, &f64)> = first
            .iter()
            .filter_map(|(u, a)| end.get(u).map(|b| (a, b)))
            .collect();
        let up = both.iter().filter(|(a, b)| b > a).count();
        helped.push(format!(
            "{arm}: {up} of {} users higher on day {last} than on day 0",
            both.len()
        ));
    }
    Some(DaysView {
        tests: data.days_tests.iter().map(test_row).collect(),
        labels: data.pseudo_labels.iter().map(label_row).collect(),
        columns: columns_keys
            .iter()
            .map(|(a, d)| format!("{a} day {d}"))
            .collect(),
        users: rows,
        helped,
    })
}
