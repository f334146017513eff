//! The view models of the comparison pages: items side by side (per-user table, paired tests,
//! overlaid offset curves, parameter differences) and a sweep's variants (table,
//! parameter-against-AUROC plots, parallel coordinates).
//!
//! The statistics are the experiment page's: each user's seeds averaged first
//! ([`seed_means`]), means and 95 % Student-t intervals over users, and paired Wilcoxon
//! signed-rank tests over the users both items scored. Every pair of items is tested, two-sided
//! unless the caller asked for a direction about `earlier − later`; with more than one pair the
//! p-values are Holm-adjusted over all pairs and the tests are labelled exploratory, since
//! nothing about them was declared before the data.

use std::collections::BTreeMap;

use gaitcast_eval::{WilcoxonOptions, holm, mean_ci, paired_by_user, wilcoxon};
use serde::Serialize;

use super::stats::{PerSeed, auroc_per_seed, seed_means};
use super::{LEVEL, alternative_name, method_name, push_unique, statistic_text};
use crate::compare::{CompareData, SweepData, SweepVariant};
use crate::error::{ReportError, Result};
use crate::format::{fixed, p_value};
use crate::plots::{self, Colors, VariantPoint, value_text};

const DASH: &str = "\u{2014}";

#[derive(Serialize)]
pub(crate) struct ItemRow {
    label: String,
    reference: String,
    kind: String,
    experiment: String,
    model: String,
    n_runs: usize,
    n_failed: usize,
    dataset: String,
    dataset_fingerprint: String,
    code_version: String,
    synthetic: bool,
}

#[derive(Serialize)]
pub(crate) struct Cell {
    item: String,
    text: String,
    best: bool,
}

#[derive(Serialize)]
pub(crate) struct UserRow {
    user: String,
    cells: Vec<Cell>,
}

#[derive(Serialize)]
pub(crate) struct Summary {
    item: String,
    mean: String,
    ci: String,
    n: usize,
}

/// One paired test between two items.
#[derive(Serialize)]
pub(crate) struct TestRow {
    a: String,
    b: String,
    /// `>`, `<` or `≠`.
    sign: &'static str,
    /// Users both items scored (the pairs, before zero differences are dropped), and who.
    n_users: usize,
    users: String,
    /// Non-zero differences ranked.
    n: String,
    mean_diff: String,
    method: String,
    statistic: String,
    /// The unrounded statistic and p, for machines (`data-` attributes).
    statistic_raw: String,
    p: String,
    p_raw: String,
    p_holm: String,
    p_holm_raw: String,
    note: String,
}

#[derive(Serialize)]
pub(crate) struct ParamView {
    key: String,
    values: Vec<String>,
}

#[derive(Serialize)]
pub(crate) struct CompareView {
    title: String,
    generated_at: String,
    synthetic: bool,
    items: Vec<ItemRow>,
    /// Whether every item's runs read one dataset (one fingerprint) and one code version.
    same_data: bool,
    same_code: bool,
    labels: Vec<String>,
    rows: Vec<UserRow>,
    summary: Vec<Summary>,
    tests: Vec<TestRow>,
    alternative: &'static str,
    /// More than one pair: Holm over the pairs, exploratory.
    family: bool,
    offset_svg: Option<String>,
    params: Vec<ParamView>,
}

/// Each user's seed-averaged AUROC per (item, user).
type Scores<'a> = BTreeMap<(&'a str, &'a str), f64>;

/// Builds the comparison page's view model.
pub(crate) fn compare(data: &CompareData) -> Result<CompareView> {
    let labels = item_labels(data)?;
    let per = auroc_per_seed(&data.user_auroc)?;
    let scores = seed_means(&per);
    let mut users: Vec<String> = Vec::new();
    for s in &data.user_auroc {
        push_unique(&mut users, &s.user);
    }
    users.sort();

    let rows = user_rows(&labels, &users, &per, &scores);
    let summary = summaries(&labels, &users, &scores);
    let (alternative, sign) = alternative_name(data.alternative);
    let tests = pair_tests(data, &labels, &users, &scores, sign)?;
    let family = tests.len() > 1;

    let colors = Colors { models: &labels };
    let offset_svg = if data.offset_curves.is_empty() {
        None
    } else {
        plots::auroc_offset(&data.offset_curves, data.rate_hz, None, &colors)?
    };
    let params = param_views(data, labels.len());
    let distinct = |f: fn(&crate::compare::CompareItem) -> &String| {
        let mut v: Vec<&String> = data.items.iter().map(f).collect();
        v.sort();
        v.dedup();
        v.len() <= 1
    };
    Ok(CompareView {
        title: data.title.clone(),
        generated_at: data.generated_at.clone().unwrap_or_default(),
        synthetic: data.items.iter().any(|i| i.synthetic),
        same_data: distinct(|i| &i.dataset_fingerprint),
        same_code: distinct(|i| &i.code_version),
        items: item_rows(data),
        labels,
        rows,
        summary,
        tests,
        alternative,
        family,
        offset_svg,
        params,
    })
}

/// The items' labels, in item order; refused when two items share one or a score names none.
fn item_labels(data: &CompareData) -> Result<Vec<String>> {
    let labels: Vec<String> = data.items.iter().map(|i| i.label.clone()).collect();
    for (i, l) in labels.iter().enumerate() {
        if labels[..i].contains(l) {
            return Err(ReportError::invalid(
                "items",
                format!("two items are labelled {l:?}; labels must be unique"),
            ));
        }
    }
    if let Some(s) = data.user_auroc.iter().find(|s| !labels.contains(&s.model)) {
        return Err(ReportError::invalid(
            "user_auroc",
            format!(
                "a score names item {:?}, which is not among the items",
                s.model
            ),
        ));
    }
    Ok(labels)
}

/// The items table: what each item is and what its runs read.
fn item_rows(data: &CompareData) -> Vec<ItemRow> {
    data.items
        .iter()
        .map(|i| ItemRow {
            label: i.label.clone(),
            reference: i.reference.clone(),
            kind: i.kind.clone(),
            experiment: i.experiment.clone(),
            model: i.model.clone(),
            n_runs: i.n_runs,
            n_failed: i.n_failed,
            dataset: i.dataset.clone(),
            dataset_fingerprint: i.dataset_fingerprint.clone(),
            code_version: i.code_version.clone(),
            synthetic: i.synthetic,
        })
        .collect()
}

/// The per-user table: one row per user, one cell per item, the best of a row marked; `n/a`
/// where an item scored the user without a finite value, a dash where it did not score them.
fn user_rows(
    labels: &[String],
    users: &[String],
    per: &PerSeed<'_>,
    scores: &Scores<'_>,
) -> Vec<UserRow> {
    let score = |item: &str, user: &str| scores.get(&(item, user)).copied();
    users
        .iter()
        .map(|u| {
            let best = labels
                .iter()
                .filter_map(|l| score(l, u))
                .fold(f64::NEG_INFINITY, f64::max);
            UserRow {
                user: u.clone(),
                cells: labels
                    .iter()
                    .map(|l| {
                        let v = score(l, u);
                        Cell {
                            item: l.clone(),
                            text: match (v, per.contains_key(&(l.as_str(), u.as_str()))) {
                                (Some(v), _) => fixed(v, 3),
                                (None, true) => "n/a".to_owned(),
                                (None, false) => DASH.to_owned(),
                            },
                            best: labels.len() > 1 && v.is_some_and(|v| v == best),
                        }
                    })
                    .collect(),
            }
        })
        .collect()
}

/// Each item's mean over users with its 95 % interval.
fn summaries(labels: &[String], users: &[String], scores: &Scores<'_>) -> Vec<Summary> {
    labels
        .iter()
        .map(|l| {
            let values: Vec<f64> = users
                .iter()
                .filter_map(|u| scores.get(&(l.as_str(), u.as_str())).copied())
                .collect();
            let (mean, ci) = super::stats::proportion_mean_and_ci(&values, |v| fixed(v, 3));
            Summary {
                item: l.clone(),
                mean,
                ci,
                n: values.len(),
            }
        })
        .collect()
}

/// A paired test of every pair in item order, `earlier − later`; with more than one pair, Holm
/// over the pairs.
fn pair_tests(
    data: &CompareData,
    labels: &[String],
    users: &[String],
    scores: &Scores<'_>,
    sign: &'static str,
) -> Result<Vec<TestRow>> {
    let mut tests = Vec::new();
    let mut ps = Vec::new();
    for (i, a) in labels.iter().enumerate() {
        for b in &labels[i + 1..] {
            let (row, p) = pair_test(data, users, scores, sign, (a, b));
            tests.push(row);
            ps.push(p);
        }
    }
    if tests.len() > 1 {
        // A test that could not be computed counts as p = 1, so that it never makes the others
        // look stronger.
        let all: Vec<f64> = ps.iter().map(|p| p.unwrap_or(1.0)).collect();
        let adjusted = holm(&all).map_err(|e| ReportError::invalid("tests", e.to_string()))?;
        for (row, a) in tests.iter_mut().zip(adjusted) {
            row.p_holm = p_value(a);
            row.p_holm_raw = a.to_string();
        }
    }
    Ok(tests)
}

/// The Wilcoxon signed-rank test of `a` against `b` over the users both scored, and its p
/// (`None` when it could not be computed; the row's note says why).
fn pair_test(
    data: &CompareData,
    users: &[String],
    scores: &Scores<'_>,
    sign: &'static str,
    (a, b): (&String, &String),
) -> (TestRow, Option<f64>) {
    let pairs = paired_by_user(scores, users, a, b);
    let mut row = TestRow {
        a: a.clone(),
        b: b.clone(),
        sign,
        n_users: pairs.len(),
        users: pairs.users.join(", "),
        n: DASH.to_owned(),
        mean_diff: pairs
            .mean_difference()
            .map_or_else(|| DASH.to_owned(), |d| fixed(d, 3)),
        method: String::new(),
        statistic: DASH.to_owned(),
        statistic_raw: String::new(),
        p: DASH.to_owned(),
        p_raw: String::new(),
        p_holm: String::new(),
        p_holm_raw: String::new(),
        note: String::new(),
    };
    let test = if pairs.is_empty() {
        Err(format!("no user was scored by both {a} and {b}"))
    } else {
        wilcoxon(
            &pairs.x,
            &pairs.y,
            &WilcoxonOptions {
                alternative: data.alternative,
                ..Default::default()
            },
        )
        .map_err(|e| e.to_string())
    };
    let p = test.as_ref().ok().map(|t| t.p_value);
    match test {
        Ok(t) => {
            row.n = t.n.to_string();
            row.method = method_name(t.method).to_owned();
            row.statistic = statistic_text(data.alternative, t.statistic);
            row.statistic_raw = t.statistic.to_string();
            row.p = p_value(t.p_value);
            row.p_raw = t.p_value.to_string();
            if t.n_zeros > 0 {
                row.note = format!("{} tied user(s) dropped", t.n_zeros);
            }
        }
        Err(why) => row.note = why,
    }
    (row, p)
}

/// The configuration keys that differ, one value per item (a dash where an item lacks it).
fn param_views(data: &CompareData, n_items: usize) -> Vec<ParamView> {
    data.params
        .iter()
        .map(|p| ParamView {
            key: p.key.clone(),
            values: (0..n_items)
                .map(|i| {
                    p.values
                        .get(i)
                        .cloned()
                        .flatten()
                        .unwrap_or_else(|| DASH.to_owned())
                })
                .collect(),
        })
        .collect()
}

#[derive(Serialize)]
pub(crate) struct VariantRow {
    label: String,
    model: String,
    /// One per key of the page; empty where the variant's model lacks the key.
    values: Vec<String>,
    n_users: usize,
    mean: String,
    mean_raw: String,
    ci: String,
    n_runs: usize,
    n_failed: usize,
    best: bool,
}

#[derive(Serialize)]
pub(crate) struct Figure {
    /// The key (parameter plots) or model (parallel coordinates) drawn.
    name: String,
    svg: String,
}

#[derive(Serialize)]
pub(crate) struct SweepView {
    experiment: String,
    synthetic: bool,
    dataset: String,
    dataset_fingerprint: String,
    code_version: String,
    generated_at: String,
    keys: Vec<String>,
    rows: Vec<VariantRow>,
    param_plots: Vec<Figure>,
    parallel_plots: Vec<Figure>,
}

/// The value of `key` of a variant, when its model has the key.
fn value_of<'v>(v: &'v SweepVariant, key: &str) -> Option<&'v serde_json::Value> {
    v.values.iter().find(|(k, _)| k == key).map(|(_, x)| x)
}

fn variant_point<'v>(
    v: &'v SweepVariant,
    keys: &[&str],
    auroc: f64,
    ci: Option<(f64, f64)>,
) -> VariantPoint<'v> {
    VariantPoint {
        label: &v.label,
        values: keys.iter().map(|k| value_of(v, k)).collect(),
        auroc,
        ci,
    }
}

/// Builds the sweep page's view model.
pub(crate) fn sweep(data: &SweepData) -> Result<SweepView> {
    let per = auroc_per_seed(&data.user_auroc)?;
    let scores = seed_means(&per);
    // Per variant: its users' values.
    let mut by_variant: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
    for ((label, _), v) in &scores {
        by_variant.entry(label).or_default().push(*v);
    }
    // (runs, mean, 95 % interval) per variant.
    type VariantStats = (usize, f64, Option<(f64, f64)>);
    let stats: Vec<VariantStats> = data
        .variants
        .iter()
        .map(|v| {
            let values = by_variant
                .get(v.label.as_str())
                .cloned()
                .unwrap_or_default();
            let mean = if values.is_empty() {
                f64::NAN
            } else {
                values.iter().sum::<f64>() / values.len() as f64
            };
            let ci = mean_ci(&values, LEVEL).ok().map(|c| (c.lower, c.upper));
            (values.len(), mean, ci)
        })
        .collect();
    let best = stats
        .iter()
        .map(|s| s.1)
        .filter(|m| m.is_finite())
        .fold(f64::NEG_INFINITY, f64::max);
    let rows = data
        .variants
        .iter()
        .zip(&stats)
        .map(|(v, (n, mean, ci))| VariantRow {
            label: v.label.clone(),
            model: v.model.clone(),
            values: data
                .keys
                .iter()
                .map(|k| value_of(v, k).map(value_text).unwrap_or_default())
                .collect(),
            n_users: *n,
            mean: fixed(*mean, 3),
            mean_raw: if mean.is_finite() {
                mean.to_string()
            } else {
                String::new()
            },
            ci: ci.map_or_else(
                || DASH.to_owned(),
                |(lo, hi)| format!("[{}, {}]", fixed(lo, 3), fixed(hi, 3)),
            ),
            n_runs: v.n_runs,
            n_failed: v.n_failed,
            best: mean.is_finite() && *mean == best,
        })
        .collect();

    // Per key: every variant that has it. Per model: its own keys and variants.
    let point = |v, keys: &[&str], i: usize| variant_point(v, keys, stats[i].1, stats[i].2);
    let keys: Vec<&str> = data.keys.iter().map(String::as_str).collect();
    let all: Vec<VariantPoint<'_>> = data
        .variants
        .iter()
        .enumerate()
        .map(|(i, v)| point(v, &keys, i))
        .collect();
    let param_plots = keys
        .iter()
        .enumerate()
        .filter_map(|(i, k)| {
            Some(Figure {
                name: (*k).to_owned(),
                svg: plots::param_plot(k, i, &all)?,
            })
        })
        .collect();
    let mut models: Vec<String> = Vec::new();
    for v in &data.variants {
        push_unique(&mut models, &v.model);
    }
    let parallel_plots = models
        .iter()
        .filter_map(|m| {
            let own: Vec<&str> = keys
                .iter()
                .copied()
                .filter(|k| {
                    data.variants
                        .iter()
                        .any(|v| &v.model == m && value_of(v, k).is_some())
                })
                .collect();
            let points: Vec<VariantPoint<'_>> = data
                .variants
                .iter()
                .enumerate()
                .filter(|(_, v)| &v.model == m)
                .map(|(i, v)| point(v, &own, i))
                .collect();
            Some(Figure {
                name: m.clone(),
                svg: plots::parallel(m, &own, &points)?,
            })
        })
        .collect();
    Ok(SweepView {
        experiment: data.experiment.clone(),
        synthetic: data.synthetic,
        dataset: data.dataset.clone(),
        dataset_fingerprint: data.dataset_fingerprint.clone(),
        code_version: data.code_version.clone(),
        generated_at: data.generated_at.clone().unwrap_or_default(),
        keys: data.keys.clone(),
        rows,
        param_plots,
        parallel_plots,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compare::CompareItem;
    use crate::input::UserScore;
    use gaitcast_eval::Alternative;

    fn item(label: &str) -> CompareItem {
        CompareItem {
            label: label.into(),
            reference: label.into(),
            kind: "experiment".into(),
            ..Default::default()
        }
    }

    fn scores(item: &str, values: &[f64]) -> Vec<UserScore> {
        values
            .iter()
            .enumerate()
            .map(|(u, a)| UserScore {
                model: item.into(),
                user: format!("u{u}"),
                auroc: *a,
                seed: Some(0),
            })
            .collect()
    }

    #[test]
    fn two_items_one_test_three_items_holm_over_three_pairs() {
        let mut data = CompareData {
            title: "a vs b".into(),
            items: vec![item("a"), item("b")],
            user_auroc: [
                scores("a", &[0.96, 0.97, 0.95, 0.98, 0.93]),
                scores("b", &[0.92, 0.90, 0.94, 0.93, 0.91]),
            ]
            .concat(),
            alternative: Alternative::Greater,
            ..Default::default()
        };
        let view = compare(&data).expect("valid");
        let [t] = view.tests.as_slice() else {
            panic!("one pair");
        };
        assert_eq!((t.n_users, t.sign), (5, ">"));
        assert_eq!(t.statistic, "W+ = 15");
        assert_eq!(t.p, "0.0312");
        assert!(!view.family && t.p_holm.is_empty());
        assert_eq!(t.users, "u0, u1, u2, u3, u4");

        data.items.push(item("c"));
        data.user_auroc.extend(scores("c", &[0.5, 0.6]));
        data.alternative = Alternative::TwoSided;
        let view = compare(&data).expect("valid");
        assert_eq!(view.tests.len(), 3);
        assert!(view.family);
        let ac = &view.tests[1];
        assert_eq!((ac.a.as_str(), ac.b.as_str(), ac.n_users), ("a", "c", 2));
        assert_eq!(ac.users, "u0, u1");
        // Holm never lowers a p-value.
        for t in &view.tests {
            let (p, h): (f64, f64) = (
                t.p_raw.parse().expect("p"),
                t.p_holm_raw.parse().expect("holm"),
            );
            assert!(h >= p, "{p} {h}");
        }
        // A user only one side scored shows a dash.
        let u4 = view.rows.iter().find(|r| r.user == "u4").expect("u4");
        assert_eq!(u4.cells[2].text, DASH);
    }

    #[test]
    fn a_score_of_an_unknown_item_or_a_repeated_label_is_refused() {
        let data = CompareData {
            items: vec![item("a")],
            user_auroc: scores("b", &[0.9]),
            ..Default::default()
        };
        assert!(compare(&data).is_err());
        let data = CompareData {
            items: vec![item("a"), item("a")],
            ..Default::default()
        };
        assert!(
            compare(&data)
                .err()
                .expect("twice")
                .to_string()
                .contains("unique")
        );
    }
}
