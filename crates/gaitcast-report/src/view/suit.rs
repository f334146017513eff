//! The suit pipeline's tables: per model, one row per held-out user, the means over users with
//! their intervals, and totals.

use std::collections::BTreeMap;

use serde::Serialize;

use super::push_unique;
use super::stats::{mean_and_ci, proportion_mean_and_ci, share_mean_and_ci};
use crate::error::{ReportError, Result};
use crate::format::{fixed, fixed_label};
use crate::input::{ExperimentData, SuitLagRow, SuitTransitionRow, SuitUserRow, TRANSITION_ORDER};

#[derive(Serialize)]
pub(crate) struct SuitRow {
    user: String,
    steps: u64,
    scored: u64,
    accuracy: String,
    switches: u64,
    missed: u64,
    latency_median: String,
    latency_mean: String,
    n_models: u64,
    /// The unrounded values, for machines (`data-value` attributes).
    accuracy_raw: String,
    latency_median_raw: String,
    latency_mean_raw: String,
}

/// Means over users (counts with one decimal), their 95 % intervals, and totals.
#[derive(Serialize)]
pub(crate) struct SuitSummary {
    accuracy: String,
    accuracy_ci: String,
    accuracy_raw: String,
    steps: String,
    scored: String,
    switches: String,
    missed: String,
    latency_median: String,
    latency_median_ci: String,
    latency_mean: String,
    /// Users with an accuracy (with a followed switch) averaged.
    n_accuracy: usize,
    n_latency: usize,
    total_steps: u64,
    total_scored: u64,
    /// Correct / scored over every step of every user.
    pooled_accuracy: String,
    total_switches: u64,
    total_missed: u64,
}

#[derive(Serialize)]
pub(crate) struct SuitModel {
    model: String,
    rows: Vec<SuitRow>,
    summary: SuitSummary,
    /// Steady and transition steps, per transition and the lag distribution; `None` when the
    /// model's evaluations predate step kinds.
    step_level: Option<StepLevel>,
}

/// One user's step-level figures.
#[derive(Serialize)]
pub(crate) struct StepLevelRow {
    user: String,
    steady: u64,
    steady_accuracy: String,
    transition_steps: u64,
    transition_accuracy: String,
    with_first_step: u64,
    before: String,
    lag_steps: String,
    lag_s: String,
    steady_accuracy_raw: String,
    transition_accuracy_raw: String,
    before_raw: String,
}

/// One transition over users: its steps' accuracy and its switches' share recognised before
/// the first new-mode step, means over the users who had it, with 95 % intervals.
#[derive(Serialize)]
pub(crate) struct TransitionSummary {
    transition: String,
    users: usize,
    steps: u64,
    accuracy: String,
    accuracy_ci: String,
    switches: u64,
    before: String,
    before_ci: String,
    lag_steps: String,
    lag_s: String,
}

/// A bin of the lag distribution.
#[derive(Serialize)]
pub(crate) struct LagBin {
    bin: String,
    switches: u64,
    share: String,
    lag_s: String,
}

#[derive(Serialize)]
pub(crate) struct StepLevel {
    rows: Vec<StepLevelRow>,
    steady_accuracy: String,
    steady_accuracy_ci: String,
    transition_accuracy: String,
    transition_accuracy_ci: String,
    before: String,
    before_ci: String,
    lag_steps: String,
    lag_steps_ci: String,
    lag_s: String,
    lag_s_ci: String,
    transitions: Vec<TransitionSummary>,
    lags: Vec<LagBin>,
}

fn share(k: u64, n: u64) -> Option<f64> {
    (n > 0).then(|| k as f64 / n as f64)
}

/// The bins of the lag distribution in reading order.
const LAG_BINS: [(&str, &str); 8] = [
    ("-2", "\u{2264} \u{2212}2 (before)"),
    ("-1", "\u{2212}1 (before)"),
    ("0", "0 (at the first new-mode step)"),
    ("1", "+1"),
    ("2", "+2"),
    ("3", "\u{2265} +3"),
    ("missed", "missed"),
    ("no first step", "no new-mode step"),
];

/// The step-level view of one model's rows, or `None` when none has step kinds.
fn step_level(
    model: &str,
    rows: &[&SuitUserRow],
    transitions: &[SuitTransitionRow],
    lags: &[SuitLagRow],
) -> Option<StepLevel> {
    let rows: Vec<&SuitUserRow> = rows
        .iter()
        .copied()
        .filter(|r| r.steady + r.transition_steps > 0)
        .collect();
    if rows.is_empty() {
        return None;
    }
    let dash = || "\u{2014}".to_owned();
    let acc = |v: f64| fixed(v, 3);
    let secs = |v: f64| fixed_label(v, 2);
    let steps = |v: f64| fixed_label(v, 1);
    let raw = |v: Option<f64>| v.map_or_else(String::new, |v| v.to_string());
    let per_user = |f: &dyn Fn(&SuitUserRow) -> Option<f64>| -> Vec<f64> {
        rows.iter()
            .filter_map(|r| f(r))
            .filter(|v| v.is_finite())
            .collect()
    };
    let steady = per_user(&|r| share(r.steady_correct, r.steady));
    let transition = per_user(&|r| share(r.transition_correct, r.transition_steps));
    let before = per_user(&|r| share(r.before, r.with_first_step));
    let lag_steps = per_user(&|r| r.lag_median_steps);
    let lag_s = per_user(&|r| r.lag_median_s);
    let (steady_accuracy, steady_accuracy_ci) = proportion_mean_and_ci(&steady, acc);
    let (transition_accuracy, transition_accuracy_ci) = proportion_mean_and_ci(&transition, acc);
    let (before_mean, before_ci) = share_mean_and_ci(&before, acc);
    let (lag_steps_mean, lag_steps_ci) = mean_and_ci(&lag_steps, steps);
    let (lag_s_mean, lag_s_ci) = mean_and_ci(&lag_s, secs);
    let of_model: Vec<&SuitTransitionRow> =
        transitions.iter().filter(|t| t.model == model).collect();
    let summaries = TRANSITION_ORDER
        .iter()
        .filter_map(|&name| {
            let of: Vec<&&SuitTransitionRow> =
                of_model.iter().filter(|t| t.transition == name).collect();
            if of.is_empty() {
                return None;
            }
            let accs: Vec<f64> = of
                .iter()
                .filter_map(|t| share(t.correct, t.steps))
                .collect();
            let befores: Vec<f64> = of
                .iter()
                .filter_map(|t| share(t.before, t.switches))
                .collect();
            let lag_steps: Vec<f64> = of.iter().filter_map(|t| t.lag_median_steps).collect();
            let lag_s: Vec<f64> = of.iter().filter_map(|t| t.lag_median_s).collect();
            let (accuracy, accuracy_ci) = proportion_mean_and_ci(&accs, acc);
            let (before, before_ci) = share_mean_and_ci(&befores, acc);
            Some(TransitionSummary {
                transition: name.replace('>', " \u{2192} "),
                users: of.len(),
                steps: of.iter().map(|t| t.steps).sum(),
                accuracy,
                accuracy_ci,
                switches: of.iter().map(|t| t.switches).sum(),
                before,
                before_ci,
                lag_steps: mean_and_ci(&lag_steps, steps).0,
                lag_s: mean_and_ci(&lag_s, secs).0,
            })
        })
        .collect();
    let of_model: Vec<&SuitLagRow> = lags.iter().filter(|l| l.model == model).collect();
    let total: u64 = of_model.iter().map(|l| l.switches).sum();
    let bins = LAG_BINS
        .iter()
        .filter_map(|&(bin, label)| {
            let l = of_model.iter().find(|l| l.bin == bin)?;
            Some(LagBin {
                bin: label.to_owned(),
                switches: l.switches,
                share: share(l.switches, total).map_or_else(dash, acc),
                lag_s: l.lag_median_s.map_or_else(dash, secs),
            })
        })
        .collect();
    Some(StepLevel {
        rows: rows
            .iter()
            .map(|r| {
                let steady = share(r.steady_correct, r.steady);
                let transition = share(r.transition_correct, r.transition_steps);
                let before = share(r.before, r.with_first_step);
                StepLevelRow {
                    user: r.user.clone(),
                    steady: r.steady,
                    steady_accuracy: steady.map_or_else(dash, acc),
                    transition_steps: r.transition_steps,
                    transition_accuracy: transition.map_or_else(dash, acc),
                    with_first_step: r.with_first_step,
                    before: before.map_or_else(dash, acc),
                    lag_steps: r.lag_median_steps.map_or_else(dash, steps),
                    lag_s: r.lag_median_s.map_or_else(dash, secs),
                    steady_accuracy_raw: raw(steady),
                    transition_accuracy_raw: raw(transition),
                    before_raw: raw(before),
                }
            })
            .collect(),
        steady_accuracy,
        steady_accuracy_ci,
        transition_accuracy,
        transition_accuracy_ci,
        before: before_mean,
        before_ci,
        lag_steps: lag_steps_mean,
        lag_steps_ci,
        lag_s: lag_s_mean,
        lag_s_ci,
        transitions: summaries,
        lags: bins,
    })
}

#[derive(Serialize)]
pub(crate) struct SuitView {
    models: Vec<SuitModel>,
    /// Whether some row pools several models (seeds) of one user.
    pooled: bool,
    eval_ids: Vec<String>,
}

/// The suit section's tables: per model, one row per user, the means over users and totals.
pub(super) fn suit(data: &ExperimentData, models: &[String]) -> Result<Option<SuitView>> {
    if data.suit.is_empty() {
        return Ok(None);
    }
    let mut seen: BTreeMap<(&str, &str), ()> = BTreeMap::new();
    for r in &data.suit {
        if seen.insert((&r.model, &r.user), ()).is_some() {
            return Err(ReportError::invalid(
                "suit",
                format!(
                    "model {:?} has two rows for user {:?}; pool its evaluations before rendering",
                    r.model, r.user
                ),
            ));
        }
    }
    let dash = || "\u{2014}".to_owned();
    let acc = |v: f64| fixed(v, 3);
    let secs = |v: f64| fixed_label(v, 2);
    let finite = |v: Option<f64>| v.filter(|v| v.is_finite());
    let raw = |v: Option<f64>| finite(v).map_or_else(String::new, |v| v.to_string());
    let view_models = models
        .iter()
        .filter(|m| data.suit.iter().any(|r| &r.model == *m))
        .map(|m| {
            let rows: Vec<&SuitUserRow> = data.suit.iter().filter(|r| &r.model == m).collect();
            let accuracies: Vec<f64> = rows.iter().filter_map(|r| finite(r.accuracy)).collect();
            let medians: Vec<f64> = rows
                .iter()
                .filter_map(|r| finite(r.latency_median_s))
                .collect();
            let means: Vec<f64> = rows
                .iter()
                .filter_map(|r| finite(r.latency_mean_s))
                .collect();
            let count_mean = |f: &dyn Fn(&SuitUserRow) -> u64| {
                fixed(
                    rows.iter().map(|r| f(r) as f64).sum::<f64>() / rows.len() as f64,
                    1,
                )
            };
            let (accuracy, accuracy_ci) = proportion_mean_and_ci(&accuracies, acc);
            let (latency_median, latency_median_ci) = mean_and_ci(&medians, secs);
            let total_scored: u64 = rows.iter().map(|r| r.scored).sum();
            let correct: f64 = rows
                .iter()
                .filter_map(|r| Some(finite(r.accuracy)? * r.scored as f64))
                .sum();
            let summary = SuitSummary {
                accuracy,
                accuracy_ci,
                accuracy_raw: if accuracies.is_empty() {
                    String::new()
                } else {
                    (accuracies.iter().sum::<f64>() / accuracies.len() as f64).to_string()
                },
                steps: count_mean(&|r| r.steps),
                scored: count_mean(&|r| r.scored),
                switches: count_mean(&|r| r.switches),
                missed: count_mean(&|r| r.missed),
                latency_median,
                latency_median_ci,
                latency_mean: mean_and_ci(&means, secs).0,
                n_accuracy: accuracies.len(),
                n_latency: medians.len(),
                total_steps: rows.iter().map(|r| r.steps).sum(),
                total_scored,
                pooled_accuracy: if total_scored > 0 {
                    acc(correct / total_scored as f64)
                } else {
                    dash()
                },
                total_switches: rows.iter().map(|r| r.switches).sum(),
                total_missed: rows.iter().map(|r| r.missed).sum(),
            };
            SuitModel {
                step_level: step_level(m, &rows, &data.suit_transitions, &data.suit_lags),
                model: m.clone(),
                rows: rows
                    .iter()
                    .map(|r| SuitRow {
                        user: r.user.clone(),
                        steps: r.steps,
                        scored: r.scored,
                        accuracy: finite(r.accuracy).map_or_else(dash, acc),
                        switches: r.switches,
                        missed: r.missed,
                        latency_median: finite(r.latency_median_s).map_or_else(dash, secs),
                        latency_mean: finite(r.latency_mean_s).map_or_else(dash, secs),
                        n_models: r.n_models.max(1),
                        accuracy_raw: raw(r.accuracy),
                        latency_median_raw: raw(r.latency_median_s),
                        latency_mean_raw: raw(r.latency_mean_s),
                    })
                    .collect(),
                summary,
            }
        })
        .collect();
    let mut eval_ids: Vec<String> = Vec::new();
    for r in &data.suit {
        if let Some(id) = &r.eval_id {
            push_unique(&mut eval_ids, id);
        }
    }
    Ok(Some(SuitView {
        models: view_models,
        pooled: data.suit.iter().any(|r| r.n_models > 1),
        eval_ids,
    }))
}
