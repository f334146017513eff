//! The suit pipeline's tables: per model, one row per held-out user, the means over users with
//! their intervals, and totals.

use std::collections::BTreeMap;

use serde::Serialize;

use super::push_unique;
use super::stats::{mean_and_ci, proportion_mean_and_ci};
use crate::error::{ReportError, Result};
use crate::format::{fixed, fixed_label};
use crate::input::{ExperimentData, SuitUserRow};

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
