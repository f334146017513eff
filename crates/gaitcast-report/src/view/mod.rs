//! The view model: what the templates show, computed and formatted here so that the templates
//! only lay it out.
//!
//! Numbers reach the templates as text (AUROC with 3 decimals, p-values with 4), and SVG as
//! markup that the templates insert unescaped: every user string in it was escaped when it was
//! written ([`crate::format::esc`]). Everything else is escaped by minijinja's HTML auto-escape.
//!
//! One module per page section — `users` (the per-user table, declared and exploratory tests,
//! seed spread), `confusion`, `offsets`, `suit`, `quality` (fit warnings, class counts, external
//! validation), `index` (the index page), `compare` (the comparison and sweep pages) — and
//! `stats`, the numbers they share apart from their shaping: user-level values (each user's
//! seeds or runs averaged first), intervals (pairing by user and the declared tests are
//! [`gaitcast_eval::paired`]'s, which the quickstart's headline uses too).
//! This module assembles the page: sections, runs, metadata, the plots, and the words every
//! Wilcoxon test is shown in (method, direction, statistic), on the experiment and comparison
//! pages alike.

mod compare;
mod confusion;
mod days;
mod index;
mod offsets;
mod quality;
mod selection;
mod stats;
mod suit;
mod users;

pub(crate) use compare::{compare, sweep};
pub(crate) use index::index;
pub(crate) use stats::DayPoint;

use gaitcast_eval::{Alternative, WilcoxonMethodUsed};
use serde::Serialize;

use self::confusion::{ConfusionView, confusion};
use self::offsets::{OffsetRow, offset_rows};
use self::quality::{ExternalRow, quality};
use self::stats::day_points;
use self::suit::{SuitView, suit};
use self::users::{DeclaredRow, ExploratoryRow, SeedSpread, UserTable, user_table};
use crate::error::Result;
use crate::format::{duration, fixed, int_label};
use crate::input::ExperimentData;
use crate::plots::{self, Colors};

/// Confidence level of every interval on the page.
pub(crate) const LEVEL: f64 = 0.95;

#[derive(Serialize)]
pub(crate) struct Section {
    id: &'static str,
    title: &'static str,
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
    cpu: String,
    memory: String,
    host: String,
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
    /// Friedman's test over three or more models.
    friedman: Option<users::FriedmanRow>,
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
    days_view: Option<days::DaysView>,
    /// The recipe selection of a `select:` experiment, per model.
    selection: Vec<selection::SelectionView>,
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

/// How a Wilcoxon test's p was computed, in words (the experiment and comparison pages' tests).
fn method_name(m: WilcoxonMethodUsed) -> &'static str {
    match m {
        WilcoxonMethodUsed::Exact => "exact",
        WilcoxonMethodUsed::Asymptotic => "normal approximation",
        WilcoxonMethodUsed::Permutation => "exact (permutation, ties)",
    }
}

/// A direction's name and the sign written between the two models: `greater` and `>`, `less`
/// and `<`, `two-sided` and `≠`.
fn alternative_name(a: Alternative) -> (&'static str, &'static str) {
    match a {
        Alternative::Greater => ("greater", ">"),
        Alternative::Less => ("less", "<"),
        Alternative::TwoSided => ("two-sided", "\u{2260}"),
    }
}

/// A rank sum as text: whole, or with one decimal when ties made it a half.
fn format_rank(r: f64) -> String {
    if (r - r.round()).abs() < 1e-9 {
        format!("{}", r.round() as i64)
    } else {
        fixed(r, 1)
    }
}

/// A signed-rank statistic as shown, named as SciPy defines it for the direction:
/// `min(W+, W−) = …` two-sided, `W+ = …` one-sided.
fn statistic_text(a: Alternative, statistic: f64) -> String {
    let name = if a == Alternative::TwoSided {
        "min(W+, W\u{2212})"
    } else {
        "W+"
    };
    format!("{name} = {}", format_rank(statistic))
}

fn push_unique(list: &mut Vec<String>, name: &str) {
    if !list.iter().any(|x| x == name) {
        list.push(name.to_owned());
    }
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
    let colors = Colors { models: &models };
    let (user_table, declared, exploratory, seed_spread) = user_table(data, &models)?;
    let friedman = users::friedman_row(data, &models)?;
    let confusion = confusion(data, &models);
    let offset_svg = plots::auroc_offset(&data.offset_curves, data.rate_hz, data.delta, &colors)?;
    let offset_rows = if offset_svg.is_some() {
        offset_rows(data, &models)
    } else {
        Vec::new()
    };
    let (timeline_svg, timeline) = timeline_section(data)?;
    let (days_svg, day_rows) = days_section(data);
    let train_svg = plots::train_curves(&data.train_curves, &colors);
    let suit = suit(data, &models)?;
    let suit_svg = if suit.is_some() {
        plots::suit(&data.suit, &colors)
    } else {
        None
    };
    let runs = run_rows(data);
    let mut view = ExperimentView {
        name: data.name.clone(),
        description: data.description.clone().unwrap_or_default(),
        synthetic: data.synthetic,
        meta: meta(data, &runs, models),
        sections: Vec::new(),
        user_table,
        declared,
        exploratory,
        friedman,
        comparisons_note: data.comparisons_note.clone().unwrap_or_default(),
        seed_spread,
        confusion,
        offset_svg,
        offset_rows,
        timeline_svg,
        timeline,
        days_svg,
        day_rows,
        days_view: days::days_view(data),
        selection: selection::selection_views(data),
        train_svg,
        n_train_runs: n_train_runs(data),
        suit,
        suit_svg,
        failed_runs: runs.iter().filter(|r| r.failed).cloned().collect(),
        runs,
        spec_yaml: data.spec_yaml.clone(),
        fit_warnings,
        class_notes,
        external,
        external_dataset: data.external_dataset.clone().unwrap_or_default(),
    };
    view.sections = sections(data, &view);
    Ok(view)
}

/// The page's sections in page order, each only where it has something to show.
fn sections(data: &ExperimentData, view: &ExperimentView) -> Vec<Section> {
    let mut sections = Vec::new();
    let mut section = |present: bool, id, title| {
        if present {
            sections.push(Section { id, title });
        }
    };
    section(!data.selection.is_empty(), "selection", "Recipe selection");
    section(
        view.user_table.is_some() || !view.declared.is_empty(),
        "users",
        "AUROC per user",
    );
    section(
        !view.confusion.is_empty(),
        "confusion",
        "Confusion matrices",
    );
    section(
        view.offset_svg.is_some(),
        "offsets",
        "AUROC over the target window",
    );
    section(
        view.timeline_svg.is_some(),
        "timeline",
        "Inference over one sequence",
    );
    section(view.suit.is_some(), "suit", "Suit pipeline");
    section(view.days_svg.is_some(), "days", "Self-labelling days");
    section(view.train_svg.is_some(), "training", "Training curves");
    section(!view.runs.is_empty(), "runs", "Runs");
    section(true, "reproduce", "Reproduce");
    sections
}

/// The classes' names, the data's or the paper's.
fn class_names(data: &ExperimentData) -> Vec<String> {
    if data.classes.is_empty() {
        crate::input::DEFAULT_CLASSES
            .iter()
            .map(|c| (*c).to_owned())
            .collect()
    } else {
        data.classes.clone()
    }
}

/// The inference over one sequence: its plot and what the section says about it (k, the input
/// window in samples and seconds, the span).
fn timeline_section(data: &ExperimentData) -> Result<(Option<String>, Option<TimelineInfo>)> {
    let Some(tl) = &data.timeline else {
        return Ok((None, None));
    };
    let Some(svg) = plots::timeline(tl, &class_names(data))? else {
        return Ok((None, None));
    };
    let span = tl.t.last().copied().unwrap_or(0.0) - tl.t[0];
    let dt = if data.rate_hz.is_finite() && data.rate_hz > 0.0 {
        1.0 / data.rate_hz
    } else if tl.t.len() > 1 {
        span / (tl.t.len() - 1) as f64
    } else {
        0.0
    };
    Ok((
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
    ))
}

/// The self-labelling days: the plot and its table, one row per arm and day (no table without
/// a plot).
fn days_section(data: &ExperimentData) -> (Option<String>, Vec<DayRow>) {
    let day_points = day_points(&data.days);
    let Some(days_svg) = plots::days(&day_points) else {
        return (None, Vec::new());
    };
    let day_rows = day_points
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
    (Some(days_svg), day_rows)
}

/// The distinct runs behind the training curves.
fn n_train_runs(data: &ExperimentData) -> usize {
    let mut ids: Vec<&str> = data
        .train_curves
        .iter()
        .map(|p| p.run_id.as_str())
        .collect();
    ids.sort_unstable();
    ids.dedup();
    ids.len()
}

/// The runs table: one row per run, failed when its status is not `done`.
fn run_rows(data: &ExperimentData) -> Vec<RunRow> {
    data.runs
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
            failed: r.status == "failed",
            error: opt(&r.error),
            wall: r.wall_s.map_or_else(String::new, duration),
            cpu: r.cpu_s.map_or_else(String::new, |c| {
                let shared = match r.shared_runs {
                    Some(n) if n > 0 => "\u{2020}",
                    _ => "",
                };
                format!("{}{shared}", duration(c))
            }),
            memory: r
                .peak_rss_mb
                .map_or_else(String::new, |m| format!("{m:.0} MiB")),
            host: opt(&r.host),
        })
        .collect()
}

/// The page's header facts: code, data, rate and δ, runs and their wall time, the models.
fn meta(data: &ExperimentData, runs: &[RunRow], models: Vec<String>) -> Meta {
    let n_failed = runs.iter().filter(|r| r.failed).count();
    let total_wall: f64 = data
        .runs
        .iter()
        .filter_map(|r| r.wall_s)
        .filter(|w| w.is_finite())
        .sum();
    Meta {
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
        n_done: runs.iter().filter(|r| r.status == "done").count(),
        n_failed,
        total_wall: if total_wall > 0.0 {
            duration(total_wall)
        } else {
            String::new()
        },
        generated_at: opt(&data.generated_at),
        models,
    }
}
