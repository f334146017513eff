//! The view model: what the templates show, computed and formatted here so that the templates
//! only lay it out.
//!
//! Numbers reach the templates as text (AUROC with 3 decimals, p-values with 4), and SVG as
//! markup that the templates insert unescaped: every user string in it was escaped when it was
//! written ([`crate::format::esc`]). Everything else is escaped by minijinja's HTML auto-escape.

use std::collections::BTreeMap;

use gaitcast_eval::{
    Alternative, ConfusionMatrix, WilcoxonMethodUsed, WilcoxonOptions, holm, mean_ci, wilcoxon,
};
use serde::Serialize;

use crate::error::{ReportError, Result};
use crate::format::{duration, fixed, fixed_label, int_label, p_value};
use crate::input::{CurveKind, DayRun, ExperimentData, IndexEntry, SuitUserRow};
use crate::plots::{self, Colors};

/// Confidence level of every interval on the page.
pub(crate) const LEVEL: f64 = 0.95;

#[derive(Serialize)]
pub(crate) struct Section {
    id: &'static str,
    title: &'static str,
}

#[derive(Serialize)]
pub(crate) struct Cell {
    model: String,
    text: String,
    /// Whether this is the best value of its row.
    best: bool,
}

#[derive(Serialize)]
pub(crate) struct UserRow {
    user: String,
    cells: Vec<Cell>,
}

#[derive(Serialize)]
pub(crate) struct Summary {
    model: String,
    mean: String,
    ci: String,
    n: usize,
}

#[derive(Serialize)]
pub(crate) struct UserTable {
    models: Vec<String>,
    rows: Vec<UserRow>,
    summary: Vec<Summary>,
}

/// One declared comparison's test, in its declared direction.
#[derive(Serialize)]
pub(crate) struct DeclaredRow {
    model: String,
    against: String,
    /// `greater`, `less` or `two-sided`.
    alternative: &'static str,
    /// `>`, `<` or `≠`, between the two models' names.
    sign: &'static str,
    metric: String,
    offset: i32,
    /// Users both models scored (the pairs tested, before zero differences are dropped).
    n_users: usize,
    /// Non-zero differences ranked.
    n: String,
    /// Mean over the paired users of `model − against`.
    mean_diff: String,
    method: String,
    statistic: String,
    p: String,
    p_holm: String,
    /// The unrounded values, for machines (`data-` attributes).
    p_raw: String,
    p_holm_raw: String,
    note: String,
}

/// Any other pair of models: two-sided, not part of the declared family.
#[derive(Serialize)]
pub(crate) struct ExploratoryRow {
    a: String,
    b: String,
    n_users: usize,
    n: String,
    /// Mean over the paired users of `a − b`.
    mean_diff: String,
    method: String,
    /// SciPy's two-sided statistic, `min(W+, W−)`.
    statistic: String,
    p: String,
    p_raw: String,
    note: String,
}

/// The spread over seeds of one model: the mean over users of each seed's values.
#[derive(Serialize)]
pub(crate) struct SeedRow {
    model: String,
    /// One entry per seed of [`SeedSpread::seeds`]; a dash where the model lacks that seed.
    means: Vec<String>,
    min: String,
    max: String,
    n_seeds: usize,
}

#[derive(Serialize)]
pub(crate) struct SeedSpread {
    seeds: Vec<String>,
    rows: Vec<SeedRow>,
}

#[derive(Serialize)]
pub(crate) struct ConfusionEntry {
    predicted: String,
    count: u64,
    frac: String,
    percent: String,
    style: String,
    dark: bool,
    diagonal: bool,
}

#[derive(Serialize)]
pub(crate) struct ConfusionRow {
    truth: String,
    total: u64,
    cells: Vec<ConfusionEntry>,
}

#[derive(Serialize)]
pub(crate) struct ConfusionView {
    model: String,
    classes: Vec<String>,
    rows: Vec<ConfusionRow>,
    col_totals: Vec<u64>,
    total: u64,
    accuracy: String,
}

#[derive(Serialize)]
pub(crate) struct OffsetRow {
    model: String,
    kind: &'static str,
    at_zero: String,
    at_delta: String,
    best: String,
    best_offset: String,
    worst: String,
    worst_offset: String,
    n_offsets: usize,
}

#[derive(Serialize)]
pub(crate) struct DayRow {
    arm: String,
    day: i64,
    mean: String,
    ci: String,
    /// New users averaged (the interval's n).
    n_users: usize,
    /// Runs (users × orderings × seeds) behind them.
    n_runs: usize,
    /// Whether the interval leaves [0, 1] (drawn clipped).
    clipped: bool,
    /// Runs whose macro AUROC averaged fewer than three classes.
    partial: usize,
}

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

#[derive(Clone, Serialize)]
pub(crate) struct RunRow {
    run_id: String,
    model: String,
    arch: String,
    fold: String,
    user: String,
    seed: String,
    arm: String,
    day: String,
    status: String,
    failed: bool,
    error: String,
    wall: String,
}

#[derive(Serialize)]
pub(crate) struct TimelineInfo {
    model: String,
    user: String,
    sequence: String,
    k: usize,
    t_k: String,
    input_window: usize,
    input_window_s: String,
    span_s: String,
}

#[derive(Serialize)]
pub(crate) struct Meta {
    code_version: String,
    dataset: String,
    dataset_fingerprint: String,
    rate_hz: String,
    delta: String,
    n_runs: usize,
    n_done: usize,
    n_failed: usize,
    total_wall: String,
    generated_at: String,
    models: Vec<String>,
}

#[derive(Serialize)]
pub(crate) struct ExperimentView {
    name: String,
    description: String,
    synthetic: bool,
    meta: Meta,
    sections: Vec<Section>,
    user_table: Option<UserTable>,
    declared: Vec<DeclaredRow>,
    exploratory: Vec<ExploratoryRow>,
    /// Why declared comparisons are missing or incomplete; empty when nothing to say.
    comparisons_note: String,
    seed_spread: Option<SeedSpread>,
    confusion: Vec<ConfusionView>,
    offset_svg: Option<String>,
    offset_rows: Vec<OffsetRow>,
    timeline_svg: Option<String>,
    timeline: Option<TimelineInfo>,
    days_svg: Option<String>,
    day_rows: Vec<DayRow>,
    train_svg: Option<String>,
    n_train_runs: usize,
    suit: Option<SuitView>,
    suit_svg: Option<String>,
    runs: Vec<RunRow>,
    failed_runs: Vec<RunRow>,
    spec_yaml: String,
    /// One line per trained model that did not learn.
    fit_warnings: Vec<String>,
    /// One line per user value whose macro AUROC averaged fewer than three classes.
    class_notes: Vec<String>,
    external: Vec<ExternalRow>,
    external_dataset: String,
}

/// External validation: one model's mean over the second dataset's users.
#[derive(Serialize)]
pub(crate) struct ExternalRow {
    model: String,
    n_users: usize,
    mean: String,
    ci: String,
}

/// The warnings of the fit check, the class-count notes and the external validation rows.
fn quality(
    data: &ExperimentData,
    models: &[String],
) -> (Vec<String>, Vec<String>, Vec<ExternalRow>) {
    let seed = |s: Option<u64>| s.map_or(String::new(), |s| format!(", seed {s}"));
    let fit = data
        .not_learned
        .iter()
        .map(|f| {
            format!(
                "{} {}{}{}: {}",
                f.model,
                f.fold.as_deref().unwrap_or("-"),
                seed(f.seed),
                if f.day > 0 {
                    format!(", day {}", f.day)
                } else {
                    String::new()
                },
                f.reasons
            )
        })
        .collect();
    let classes = data
        .partial_classes
        .iter()
        .map(|c| match c.auroc {
            Some(a) => format!(
                "{} {}{}: {a:.3} averages {} of 3 classes",
                c.model,
                c.user,
                seed(c.seed),
                c.n_classes
            ),
            None => format!(
                "{} {}{}: no AUROC (the scored steps hold {} class)",
                c.model,
                c.user,
                seed(c.seed),
                c.n_classes
            ),
        })
        .collect();
    let external = models
        .iter()
        .filter_map(|m| {
            // The user is the unit: each user's seeds averaged first.
            let mut per_user: std::collections::BTreeMap<&str, Vec<f64>> = Default::default();
            for u in data.external_auroc.iter().filter(|u| &u.model == m) {
                per_user.entry(u.user.as_str()).or_default().push(u.auroc);
            }
            if per_user.is_empty() {
                return None;
            }
            let values: Vec<f64> = per_user
                .values()
                .map(|v| v.iter().sum::<f64>() / v.len() as f64)
                .collect();
            let (mean, ci) = mean_and_ci(&values, |v| format!("{v:.3}"));
            Some(ExternalRow {
                model: m.clone(),
                n_users: values.len(),
                mean,
                ci,
            })
        })
        .collect();
    (fit, classes, external)
}

/// The models in order of first appearance over every input list.
fn model_order(data: &ExperimentData) -> Vec<String> {
    let mut models: Vec<String> = Vec::new();
    let names = data
        .runs
        .iter()
        .map(|r| &r.model)
        .chain(data.user_auroc.iter().map(|s| &s.model))
        .chain(data.offset_curves.iter().map(|c| &c.model))
        .chain(data.confusion.iter().map(|c| &c.model))
        .chain(data.train_curves.iter().map(|t| &t.model))
        .chain(data.timeline.iter().map(|t| &t.model))
        .chain(data.suit.iter().map(|r| &r.model));
    for name in names {
        if !models.contains(name) {
            models.push(name.clone());
        }
    }
    models
}

fn push_unique(list: &mut Vec<String>, name: &str) {
    if !list.iter().any(|x| x == name) {
        list.push(name.to_owned());
    }
}

/// Per (model, user): the values of each seed, in seed order. `what` names the input list.
type PerSeed<'a> = BTreeMap<(&'a str, &'a str), BTreeMap<Option<u64>, f64>>;

fn per_seed<'a>(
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

/// The user-level value of each (model, user): the mean over its seeds. Seeds of one user share
/// the user's data, so they are not independent: every mean, interval and test over users uses
/// this value once per user. A user with a non-finite seed value has none.
fn seed_means<'a>(per: &PerSeed<'a>) -> BTreeMap<(&'a str, &'a str), f64> {
    per.iter()
        .filter_map(|(k, seeds)| {
            let v: Vec<f64> = seeds.values().copied().collect();
            v.iter()
                .all(|x| x.is_finite())
                .then(|| (*k, v.iter().sum::<f64>() / v.len() as f64))
        })
        .collect()
}

/// The per-seed means over users of each model, when some model has several seeds.
fn seed_spread(per: &PerSeed<'_>, models: &[String]) -> Option<SeedSpread> {
    let mut seeds: Vec<Option<u64>> = per.values().flat_map(|s| s.keys().copied()).collect();
    seeds.sort_unstable();
    seeds.dedup();
    let several = models.iter().any(|m| {
        let mut own: Vec<Option<u64>> = per
            .iter()
            .filter(|((pm, _), _)| pm == m)
            .flat_map(|(_, s)| s.keys().copied())
            .collect();
        own.sort_unstable();
        own.dedup();
        own.len() > 1
    });
    if !several {
        return None;
    }
    let rows = models
        .iter()
        .map(|m| {
            let means: Vec<Option<f64>> = seeds
                .iter()
                .map(|seed| {
                    let v: Vec<f64> = per
                        .iter()
                        .filter(|((pm, _), _)| pm == m)
                        .filter_map(|(_, s)| s.get(seed).copied())
                        .filter(|v| v.is_finite())
                        .collect();
                    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
                })
                .collect();
            let present: Vec<f64> = means.iter().flatten().copied().collect();
            let dash = || "\u{2014}".to_owned();
            SeedRow {
                model: m.clone(),
                means: means
                    .iter()
                    .map(|v| v.map_or_else(dash, |v| fixed(v, 3)))
                    .collect(),
                min: present
                    .iter()
                    .copied()
                    .reduce(f64::min)
                    .map_or_else(dash, |v| fixed(v, 3)),
                max: present
                    .iter()
                    .copied()
                    .reduce(f64::max)
                    .map_or_else(dash, |v| fixed(v, 3)),
                n_seeds: present.len(),
            }
        })
        .collect();
    Some(SeedSpread {
        seeds: seeds
            .iter()
            .map(|s| s.map_or_else(|| "(none)".to_owned(), |s| s.to_string()))
            .collect(),
        rows,
    })
}

/// The users both models have a user-level value for, as `(x, y)` pairs in user order.
fn paired(
    values: &BTreeMap<(&str, &str), f64>,
    users: &[String],
    a: &str,
    b: &str,
) -> Vec<(f64, f64)> {
    users
        .iter()
        .filter_map(|u| {
            Some((
                *values.get(&(a, u.as_str()))?,
                *values.get(&(b, u.as_str()))?,
            ))
        })
        .collect()
}

fn method_name(m: WilcoxonMethodUsed) -> &'static str {
    match m {
        WilcoxonMethodUsed::Exact => "exact",
        WilcoxonMethodUsed::Asymptotic => "normal approximation",
        WilcoxonMethodUsed::Permutation => "exact (permutation, ties)",
    }
}

fn zeros_note(n_zeros: usize) -> String {
    if n_zeros > 0 {
        format!("{n_zeros} tied user(s) dropped")
    } else {
        String::new()
    }
}

/// The declared comparisons, tested as declared and Holm-adjusted over the declared set.
fn declared_tests(
    data: &ExperimentData,
    auroc: &PerSeed<'_>,
    users: &[String],
) -> Result<Vec<DeclaredRow>> {
    if data.comparisons.is_empty() {
        return Ok(Vec::new());
    }
    let dash = || "\u{2014}".to_owned();
    let mut rows = Vec::new();
    let mut ps: Vec<Option<f64>> = Vec::new();
    for c in &data.comparisons {
        // AUROC at the current time comes from the per-user table's own input.
        let values = if c.metric == "auroc" && c.offset == 0 {
            seed_means(auroc)
        } else {
            seed_means(&per_seed(
                data.metric_scores
                    .iter()
                    .filter(|s| s.metric == c.metric && s.offset == c.offset)
                    .map(|s| (s.model.as_str(), s.user.as_str(), s.seed, s.value)),
                "metric_scores",
            )?)
        };
        let mut all_users: Vec<String> = users.to_vec();
        for (_, u) in values.keys() {
            push_unique(&mut all_users, u);
        }
        let pairs = paired(&values, &all_users, &c.model, &c.against);
        let (x, y): (Vec<f64>, Vec<f64>) = pairs.iter().copied().unzip();
        let mean_diff = if pairs.is_empty() {
            dash()
        } else {
            fixed(
                pairs.iter().map(|(a, b)| a - b).sum::<f64>() / pairs.len() as f64,
                3,
            )
        };
        let (alternative, sign) = match c.alternative {
            Alternative::Greater => ("greater", ">"),
            Alternative::Less => ("less", "<"),
            Alternative::TwoSided => ("two-sided", "\u{2260}"),
        };
        let test = if pairs.is_empty() {
            Err(format!(
                "no user has both a {} and a {} value of {} at offset {}",
                c.model, c.against, c.metric, c.offset
            ))
        } else {
            wilcoxon(
                &x,
                &y,
                &WilcoxonOptions {
                    alternative: c.alternative,
                    ..Default::default()
                },
            )
            .map_err(|e| e.to_string())
        };
        ps.push(test.as_ref().ok().map(|t| t.p_value));
        let row = match test {
            Ok(t) => DeclaredRow {
                model: c.model.clone(),
                against: c.against.clone(),
                alternative,
                sign,
                metric: c.metric.clone(),
                offset: c.offset,
                n_users: pairs.len(),
                n: t.n.to_string(),
                mean_diff,
                method: method_name(t.method).to_owned(),
                statistic: format!(
                    "{} = {}",
                    if c.alternative == Alternative::TwoSided {
                        "min(W+, W\u{2212})"
                    } else {
                        "W+"
                    },
                    format_rank(t.statistic)
                ),
                p: p_value(t.p_value),
                p_holm: String::new(),
                p_raw: t.p_value.to_string(),
                p_holm_raw: String::new(),
                note: zeros_note(t.n_zeros),
            },
            Err(why) => DeclaredRow {
                model: c.model.clone(),
                against: c.against.clone(),
                alternative,
                sign,
                metric: c.metric.clone(),
                offset: c.offset,
                n_users: pairs.len(),
                n: dash(),
                mean_diff,
                method: String::new(),
                statistic: dash(),
                p: dash(),
                p_holm: String::new(),
                p_raw: String::new(),
                p_holm_raw: String::new(),
                note: format!("{why}; counted as p = 1 in the Holm family"),
            },
        };
        rows.push(row);
    }
    // The family is the declared set: a test that could not be computed still counts, as p = 1,
    // so that a missing result never makes the others look stronger.
    let family: Vec<f64> = ps.iter().map(|p| p.unwrap_or(1.0)).collect();
    let adjusted = holm(&family).map_err(|e| ReportError::invalid("comparisons", e.to_string()))?;
    for (row, a) in rows.iter_mut().zip(adjusted) {
        row.p_holm = p_value(a);
        row.p_holm_raw = a.to_string();
    }
    Ok(rows)
}

/// Per-user table (seed means), the seed spread, and the tests: the declared comparisons and,
/// for every other pair of models, an exploratory two-sided test.
#[allow(clippy::type_complexity)]
fn user_table(
    data: &ExperimentData,
    models: &[String],
) -> Result<(
    Option<UserTable>,
    Vec<DeclaredRow>,
    Vec<ExploratoryRow>,
    Option<SeedSpread>,
)> {
    let per = per_seed(
        data.user_auroc
            .iter()
            .map(|s| (s.model.as_str(), s.user.as_str(), s.seed, s.auroc)),
        "user_auroc",
    )?;
    let mut users: Vec<String> = Vec::new();
    for s in &data.user_auroc {
        push_unique(&mut users, &s.user);
    }
    let declared = declared_tests(data, &per, &users)?;
    if data.user_auroc.is_empty() {
        return Ok((None, declared, Vec::new(), None));
    }
    let mut table_models: Vec<String> = Vec::new();
    for m in models {
        if data.user_auroc.iter().any(|s| &s.model == m) {
            table_models.push(m.clone());
        }
    }
    let scores = seed_means(&per);
    let score = |m: &str, u: &str| scores.get(&(m, u)).copied();

    let rows = users
        .iter()
        .map(|u| {
            let best = table_models
                .iter()
                .filter_map(|m| score(m, u))
                .fold(f64::NEG_INFINITY, f64::max);
            let cells = table_models
                .iter()
                .map(|m| {
                    let v = score(m, u);
                    Cell {
                        model: m.clone(),
                        text: match (v, per.contains_key(&(m.as_str(), u.as_str()))) {
                            (Some(v), _) => fixed(v, 3),
                            (None, true) => "n/a".to_owned(),
                            (None, false) => "\u{2014}".to_owned(),
                        },
                        best: table_models.len() > 1 && v.is_some_and(|v| v == best),
                    }
                })
                .collect();
            UserRow {
                user: u.clone(),
                cells,
            }
        })
        .collect();

    let summary = table_models
        .iter()
        .map(|m| {
            let values: Vec<f64> = users.iter().filter_map(|u| score(m, u)).collect();
            let (mean, ci) = mean_and_ci(&values, |v| fixed(v, 3));
            Summary {
                model: m.clone(),
                mean,
                ci,
                n: values.len(),
            }
        })
        .collect();

    // Exploratory: every pair of table models not declared (in either order) for AUROC at k.
    let is_declared = |a: &str, b: &str| {
        data.comparisons.iter().any(|c| {
            c.metric == "auroc"
                && c.offset == 0
                && ((c.model == a && c.against == b) || (c.model == b && c.against == a))
        })
    };
    let mut exploratory = Vec::new();
    for (i, a) in table_models.iter().enumerate() {
        for b in &table_models[i + 1..] {
            if is_declared(a, b) {
                continue;
            }
            let pairs = paired(&scores, &users, a, b);
            if pairs.is_empty() {
                continue;
            }
            let (x, y): (Vec<f64>, Vec<f64>) = pairs.iter().copied().unzip();
            let mean_diff = fixed(
                pairs.iter().map(|(p, q)| p - q).sum::<f64>() / pairs.len() as f64,
                3,
            );
            exploratory.push(match wilcoxon(&x, &y, &WilcoxonOptions::default()) {
                Ok(t) => ExploratoryRow {
                    a: a.clone(),
                    b: b.clone(),
                    n_users: pairs.len(),
                    n: t.n.to_string(),
                    mean_diff,
                    method: method_name(t.method).to_owned(),
                    statistic: format_rank(t.statistic),
                    p: p_value(t.p_value),
                    p_raw: t.p_value.to_string(),
                    note: zeros_note(t.n_zeros),
                },
                Err(e) => ExploratoryRow {
                    a: a.clone(),
                    b: b.clone(),
                    n_users: pairs.len(),
                    n: "\u{2014}".to_owned(),
                    mean_diff,
                    method: String::new(),
                    statistic: "\u{2014}".to_owned(),
                    p: "\u{2014}".to_owned(),
                    p_raw: String::new(),
                    note: e.to_string(),
                },
            });
        }
    }
    let spread = seed_spread(&per, &table_models);
    Ok((
        Some(UserTable {
            models: table_models,
            rows,
            summary,
        }),
        declared,
        exploratory,
        spread,
    ))
}

/// The self-labelling days over users: per series and day, each user's runs (orderings, seeds)
/// averaged first, then the mean and 95 % t-interval over users.
fn day_points(days: &[DayRun]) -> Vec<DayPoint> {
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
            let ci = mean_ci(&per_user, LEVEL).ok();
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

fn format_rank(r: f64) -> String {
    if (r - r.round()).abs() < 1e-9 {
        format!("{}", r.round() as i64)
    } else {
        fixed(r, 1)
    }
}

/// Confusion matrices per model, with a shade that grows with the row fraction.
fn confusion(data: &ExperimentData, models: &[String]) -> Vec<ConfusionView> {
    let mut classes: Vec<String> = data.classes.clone();
    for c in &data.confusion {
        push_unique(&mut classes, &c.truth);
        push_unique(&mut classes, &c.predicted);
    }
    let index = |name: &str| classes.iter().position(|c| c == name).unwrap_or(0);
    models
        .iter()
        .filter(|m| data.confusion.iter().any(|c| &c.model == *m))
        .map(|m| {
            let k = classes.len();
            let mut cm = ConfusionMatrix {
                counts: vec![vec![0; k]; k],
            };
            for c in data.confusion.iter().filter(|c| &c.model == m) {
                cm.counts[index(&c.truth)][index(&c.predicted)] += c.count;
            }
            let norm = cm.row_normalized();
            let rows = classes
                .iter()
                .enumerate()
                .map(|(i, truth)| ConfusionRow {
                    truth: truth.clone(),
                    total: cm.counts[i].iter().sum(),
                    cells: classes
                        .iter()
                        .enumerate()
                        .map(|(j, predicted)| {
                            let f = norm[i][j];
                            ConfusionEntry {
                                predicted: predicted.clone(),
                                count: cm.counts[i][j],
                                frac: fixed(f, 3),
                                percent: format!("{:.1} %", f * 100.0),
                                style: shade(f),
                                dark: f > 0.55,
                                diagonal: i == j,
                            }
                        })
                        .collect(),
                })
                .collect();
            let col_totals = (0..k)
                .map(|j| cm.counts.iter().map(|r| r[j]).sum())
                .collect();
            ConfusionView {
                model: m.clone(),
                classes: classes.clone(),
                rows,
                col_totals,
                total: cm.total(),
                accuracy: cm
                    .accuracy()
                    .map_or_else(|| "n/a".to_owned(), |a| fixed(a, 3)),
            }
        })
        .collect()
}

/// A blue background whose strength is the row fraction (the paper's Fig. 4 colour map).
fn shade(f: f64) -> String {
    let f = if f.is_finite() {
        f.clamp(0.0, 1.0)
    } else {
        0.0
    };
    // From near-white (247, 251, 255) to dark blue (8, 48, 107), like Matplotlib's "Blues".
    let mix = |a: f64, b: f64| (a + (b - a) * f).round() as u8;
    format!(
        "background-color: rgb({}, {}, {})",
        mix(247.0, 8.0),
        mix(251.0, 48.0),
        mix(255.0, 107.0)
    )
}

/// Headline numbers of each offset curve.
fn offset_rows(data: &ExperimentData, models: &[String]) -> Vec<OffsetRow> {
    let mut rows = Vec::new();
    for kind in [CurveKind::Model, CurveKind::Repeat] {
        for m in models {
            let pts: Vec<_> = data
                .offset_curves
                .iter()
                .filter(|p| &p.model == m && p.kind == kind && p.auroc.is_finite())
                .collect();
            if pts.is_empty() {
                continue;
            }
            let at = |o: i32| {
                pts.iter()
                    .find(|p| p.offset == o)
                    .map_or_else(|| "\u{2014}".to_owned(), |p| fixed(p.auroc, 3))
            };
            let best = pts.iter().copied().max_by(|a, b| {
                a.auroc
                    .total_cmp(&b.auroc)
                    .then_with(|| b.offset.abs().cmp(&a.offset.abs()))
            });
            let worst = pts
                .iter()
                .copied()
                .min_by(|a, b| a.auroc.total_cmp(&b.auroc));
            rows.push(OffsetRow {
                model: m.clone(),
                kind: kind.as_str(),
                at_zero: at(0),
                at_delta: data.delta.map_or_else(|| "\u{2014}".to_owned(), at),
                best: best.map_or_else(String::new, |p| fixed(p.auroc, 3)),
                best_offset: best.map_or_else(String::new, |p| int_label(i64::from(p.offset))),
                worst: worst.map_or_else(String::new, |p| fixed(p.auroc, 3)),
                worst_offset: worst.map_or_else(String::new, |p| int_label(i64::from(p.offset))),
                n_offsets: pts.len(),
            });
        }
    }
    rows
}

/// Mean and 95 % interval over `values` as text, each number written by `fmt`.
fn mean_and_ci(values: &[f64], fmt: impl Fn(f64) -> String) -> (String, String) {
    match mean_ci(values, LEVEL) {
        Ok(ci) => (
            fmt(ci.mean),
            format!("[{}, {}]", fmt(ci.lower), fmt(ci.upper)),
        ),
        Err(_) if values.len() == 1 => (fmt(values[0]), "\u{2014}".to_owned()),
        Err(_) => ("\u{2014}".to_owned(), "\u{2014}".to_owned()),
    }
}

/// The suit section's tables: per model, one row per user, the means over users and totals.
fn suit(data: &ExperimentData, models: &[String]) -> Result<Option<SuitView>> {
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
            let (accuracy, accuracy_ci) = mean_and_ci(&accuracies, acc);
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

fn opt<T: ToString>(v: &Option<T>) -> String {
    v.as_ref().map_or_else(String::new, ToString::to_string)
}

fn or_unknown(s: &str) -> String {
    if s.trim().is_empty() {
        "(not recorded)".to_owned()
    } else {
        s.to_owned()
    }
}

/// Builds the experiment page's view model.
pub(crate) fn experiment(data: &ExperimentData) -> Result<ExperimentView> {
    let models = model_order(data);
    let (fit_warnings, class_notes, external) = quality(data, &models);
    let classes: Vec<String> = if data.classes.is_empty() {
        crate::input::DEFAULT_CLASSES
            .iter()
            .map(|c| (*c).to_owned())
            .collect()
    } else {
        data.classes.clone()
    };
    let colors = Colors { models: &models };
    let (user_table, declared, exploratory, seed_spread) = user_table(data, &models)?;
    let confusion = confusion(data, &models);
    let offset_svg = plots::auroc_offset(&data.offset_curves, data.rate_hz, data.delta, &colors)?;
    let offset_rows = if offset_svg.is_some() {
        offset_rows(data, &models)
    } else {
        Vec::new()
    };
    let (timeline_svg, timeline) = match &data.timeline {
        Some(tl) => match plots::timeline(tl, &classes)? {
            Some(svg) => {
                let span = tl.t.last().copied().unwrap_or(0.0) - tl.t[0];
                let dt = if data.rate_hz.is_finite() && data.rate_hz > 0.0 {
                    1.0 / data.rate_hz
                } else if tl.t.len() > 1 {
                    span / (tl.t.len() - 1) as f64
                } else {
                    0.0
                };
                (
                    Some(svg),
                    Some(TimelineInfo {
                        model: tl.model.clone(),
                        user: opt(&tl.user),
                        sequence: opt(&tl.sequence),
                        k: tl.k,
                        t_k: fixed(tl.t[tl.k], 2),
                        input_window: tl.input_window,
                        input_window_s: fixed(dt * tl.input_window as f64, 2),
                        span_s: fixed(span, 1),
                    }),
                )
            }
            None => (None, None),
        },
        None => (None, None),
    };
    let day_points = day_points(&data.days);
    let days_svg = plots::days(&day_points);
    let mut day_rows: Vec<DayRow> = day_points
        .iter()
        .map(|d| DayRow {
            arm: d.series.clone(),
            day: d.day,
            mean: fixed(d.mean, 3),
            ci: match d.ci {
                Some((lo, hi)) => format!("[{}, {}]", fixed(lo, 3), fixed(hi, 3)),
                None => "\u{2014}".to_owned(),
            },
            n_users: d.n_users,
            n_runs: d.runs.len(),
            clipped: d.ci.is_some_and(|(lo, hi)| lo < 0.0 || hi > 1.0),
            partial: data
                .days
                .iter()
                .filter(|r| {
                    r.day == d.day
                        && (d.series == r.arm || d.series == format!("{} {}", r.model, r.arm))
                        && r.n_classes.is_some_and(|n| n < 3)
                })
                .count(),
        })
        .collect();
    if days_svg.is_none() {
        day_rows.clear();
    }
    let train_svg = plots::train_curves(&data.train_curves, &colors);
    let suit = suit(data, &models)?;
    let suit_svg = if suit.is_some() {
        plots::suit(&data.suit, &colors)
    } else {
        None
    };
    let n_train_runs = {
        let mut ids: Vec<&str> = data
            .train_curves
            .iter()
            .map(|p| p.run_id.as_str())
            .collect();
        ids.sort_unstable();
        ids.dedup();
        ids.len()
    };
    let runs: Vec<RunRow> = data
        .runs
        .iter()
        .map(|r| RunRow {
            run_id: r.run_id.clone(),
            model: r.model.clone(),
            arch: r.arch.clone(),
            fold: opt(&r.fold),
            user: opt(&r.user),
            seed: opt(&r.seed),
            arm: opt(&r.arm),
            day: opt(&r.day),
            status: r.status.clone(),
            failed: r.status != "done",
            error: opt(&r.error),
            wall: r.wall_s.map_or_else(String::new, duration),
        })
        .collect();
    let n_failed = runs.iter().filter(|r| r.failed).count();
    let total_wall: f64 = data
        .runs
        .iter()
        .filter_map(|r| r.wall_s)
        .filter(|w| w.is_finite())
        .sum();

    let mut sections = Vec::new();
    let mut section = |present: bool, id, title| {
        if present {
            sections.push(Section { id, title });
        }
    };
    section(
        user_table.is_some() || !declared.is_empty(),
        "users",
        "AUROC per user",
    );
    section(!confusion.is_empty(), "confusion", "Confusion matrices");
    section(
        offset_svg.is_some(),
        "offsets",
        "AUROC over the target window",
    );
    section(
        timeline_svg.is_some(),
        "timeline",
        "Inference over one sequence",
    );
    section(suit.is_some(), "suit", "Suit pipeline");
    section(days_svg.is_some(), "days", "Self-labelling days");
    section(train_svg.is_some(), "training", "Training curves");
    section(!runs.is_empty(), "runs", "Runs");
    section(true, "reproduce", "Reproduce");

    Ok(ExperimentView {
        name: data.name.clone(),
        description: data.description.clone().unwrap_or_default(),
        synthetic: data.synthetic,
        meta: Meta {
            code_version: or_unknown(&data.code_version),
            dataset: or_unknown(&data.dataset),
            dataset_fingerprint: or_unknown(&data.dataset_fingerprint),
            rate_hz: if data.rate_hz.is_finite() && data.rate_hz > 0.0 {
                format!("{} Hz", fixed(data.rate_hz, 1).trim_end_matches(".0"))
            } else {
                String::new()
            },
            delta: data.delta.map_or_else(String::new, |d| {
                if data.rate_hz > 0.0 {
                    format!(
                        "{} samples ({} s)",
                        int_label(i64::from(d)),
                        crate::format::fixed_label(f64::from(d) / data.rate_hz, 2)
                    )
                } else {
                    format!("{} samples", int_label(i64::from(d)))
                }
            }),
            n_runs: runs.len(),
            n_done: runs.len() - n_failed,
            n_failed,
            total_wall: if total_wall > 0.0 {
                duration(total_wall)
            } else {
                String::new()
            },
            generated_at: opt(&data.generated_at),
            models,
        },
        sections,
        user_table,
        declared,
        exploratory,
        comparisons_note: data.comparisons_note.clone().unwrap_or_default(),
        seed_spread,
        confusion,
        offset_svg,
        offset_rows,
        timeline_svg,
        timeline,
        days_svg,
        day_rows,
        train_svg,
        n_train_runs,
        suit,
        suit_svg,
        failed_runs: runs.iter().filter(|r| r.failed).cloned().collect(),
        runs,
        spec_yaml: data.spec_yaml.clone(),
        fit_warnings,
        class_notes,
        external,
        external_dataset: data.external_dataset.clone().unwrap_or_default(),
    })
}

#[derive(Serialize)]
pub(crate) struct IndexRow {
    name: String,
    href: String,
    description: String,
    dataset: String,
    code_version: String,
    synthetic: bool,
    models: String,
    n_runs: usize,
    n_failed: usize,
    headline: String,
    generated_at: String,
}

#[derive(Serialize)]
pub(crate) struct IndexView {
    entries: Vec<IndexRow>,
}

/// Whether `href` is a relative link inside the reports folder.
fn relative_link(href: &str) -> bool {
    let scheme = href
        .split(['/', '?', '#'])
        .next()
        .is_some_and(|first| first.contains(':'));
    !(href.is_empty() || scheme || href.starts_with('/') || href.starts_with('\\'))
}

/// Builds the index page's view model.
pub(crate) fn index(entries: &[IndexEntry]) -> Result<IndexView> {
    let entries = entries
        .iter()
        .map(|e| {
            if !relative_link(&e.href) {
                return Err(ReportError::invalid(
                    format!("index entry {:?}", e.name),
                    format!(
                        "href {:?} is not a relative link inside the reports folder",
                        e.href
                    ),
                ));
            }
            Ok(IndexRow {
                name: e.name.clone(),
                href: e.href.clone(),
                description: e.description.clone().unwrap_or_default(),
                dataset: e.dataset.clone(),
                code_version: e.code_version.clone(),
                synthetic: e.synthetic,
                models: e.models.join(", "),
                n_runs: e.n_runs,
                n_failed: e.n_failed,
                headline: e.headline.clone().unwrap_or_default(),
                generated_at: e.generated_at.clone().unwrap_or_default(),
            })
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(IndexView { entries })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn links() {
        assert!(relative_link("paper-current-time/index.html"));
        assert!(relative_link("a/b.html#users"));
        assert!(!relative_link("https://example.org/x"));
        assert!(!relative_link("javascript:alert(1)"));
        assert!(!relative_link("/etc/passwd"));
        assert!(!relative_link("//host/x"));
        assert!(!relative_link(""));
    }

    #[test]
    fn shades_run_from_light_to_dark() {
        assert_eq!(shade(0.0), "background-color: rgb(247, 251, 255)");
        assert_eq!(shade(1.0), "background-color: rgb(8, 48, 107)");
    }
}
