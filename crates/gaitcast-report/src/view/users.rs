//! The per-user AUROC table and its tests: the seed means per user, the spread over seeds, the
//! declared comparisons (in their declared direction, Holm-adjusted over the declared set) and
//! the exploratory two-sided pairs.

use gaitcast_eval::{
    EvalError, WilcoxonOptions, WilcoxonResult, declared_test, holm_declared, paired_by_user,
    wilcoxon,
};
use serde::Serialize;

use super::stats::{PerSeed, auroc_per_seed, per_seed, proportion_mean_and_ci, seed_means};
use super::{alternative_name, format_rank, method_name, push_unique, statistic_text};
use crate::error::{ReportError, Result};
use crate::format::{fixed, p_value};
use crate::input::ExperimentData;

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
    /// Mean over the paired users of `model − against`, and the test.
    #[serde(flatten)]
    test: TestCells,
    p_holm: String,
    /// The unrounded Holm-adjusted p, for machines (`data-` attributes).
    p_holm_raw: String,
    /// `declared` or `exploratory`, and the registry's reason with both dates.
    status: &'static str,
    status_detail: String,
}

/// Any other pair of models: two-sided, not part of the declared family.
#[derive(Serialize)]
pub(crate) struct ExploratoryRow {
    a: String,
    b: String,
    /// Mean over the paired users of `a − b`, and the test (SciPy's two-sided statistic,
    /// `min(W+, W−)`).
    #[serde(flatten)]
    test: TestCells,
    /// Holm over the exploratory pairs shown (the post-hoc tests of Friedman's).
    p_holm: String,
}

/// Friedman's test over the models of the user table (three or more), on the users every one
/// of them scored (AUROC at k, seeds averaged); exploratory, as the pairs below it.
#[derive(Serialize)]
pub(crate) struct FriedmanRow {
    models: Vec<String>,
    n: usize,
    statistic: String,
    p: String,
    note: String,
}

/// [`FriedmanRow`] of `data`, when three or more models have per-user scores.
pub(super) fn friedman_row(
    data: &ExperimentData,
    models: &[String],
) -> Result<Option<FriedmanRow>> {
    let per = auroc_per_seed(&data.user_auroc)?;
    let scores = seed_means(&per);
    let table: Vec<&String> = models
        .iter()
        .filter(|m| data.user_auroc.iter().any(|s| &s.model == *m))
        .collect();
    if table.len() < 3 {
        return Ok(None);
    }
    let mut users: Vec<String> = Vec::new();
    for s in &data.user_auroc {
        push_unique(&mut users, &s.user);
    }
    let blocks: Vec<Vec<f64>> = users
        .iter()
        .filter_map(|u| {
            table
                .iter()
                .map(|m| scores.get(&(m.as_str(), u.as_str())).copied())
                .collect::<Option<Vec<f64>>>()
        })
        .collect();
    let (statistic, p, note) = match gaitcast_eval::friedman(&blocks) {
        Ok(f) => (
            format!("{:.3}", f.statistic),
            p_value(f.p_value),
            String::new(),
        ),
        Err(e) => ("\u{2014}".to_owned(), "\u{2014}".to_owned(), e.to_string()),
    };
    Ok(Some(FriedmanRow {
        models: table.into_iter().cloned().collect(),
        n: blocks.len(),
        statistic,
        p,
        note,
    }))
}

/// The cells of one paired Wilcoxon test, declared or exploratory: dashes until a test ran
/// ([`TestCells::ran`]), and a note that says why when it could not.
#[derive(Serialize)]
struct TestCells {
    /// Users both models scored (the pairs tested, before zero differences are dropped).
    n_users: usize,
    /// Non-zero differences ranked.
    n: String,
    mean_diff: String,
    /// The Hodges–Lehmann estimate of the paired difference with its exact 95 % interval
    /// (`gaitcast_eval::hodges_lehmann`), and that interval's achieved level when it falls
    /// short of 95 % (too few users).
    hl: String,
    method: String,
    statistic: String,
    p: String,
    /// The unrounded p, for machines (`data-` attributes).
    p_raw: String,
    note: String,
}

impl TestCells {
    fn new(n_users: usize, mean_diff: String) -> Self {
        let dash = || "\u{2014}".to_owned();
        Self {
            n_users,
            n: dash(),
            mean_diff,
            hl: dash(),
            method: String::new(),
            statistic: dash(),
            p: dash(),
            p_raw: String::new(),
            note: String::new(),
        }
    }

    /// Fills in a test that ran on the paired values `x − y`; `statistic` is its statistic as
    /// shown.
    fn ran(&mut self, t: &WilcoxonResult, statistic: String, x: &[f64], y: &[f64]) {
        let d: Vec<f64> = x.iter().zip(y).map(|(a, b)| a - b).collect();
        if let Ok(hl) = gaitcast_eval::hodges_lehmann(&d, super::LEVEL) {
            let short = if hl.level < super::LEVEL - 1e-12 {
                format!(" (level {})", fixed(hl.level, 2))
            } else {
                String::new()
            };
            self.hl = format!(
                "{} [{}, {}]{short}",
                fixed(hl.estimate, 3),
                fixed(hl.low, 3),
                fixed(hl.high, 3)
            );
        }
        self.n = t.n.to_string();
        self.method = method_name(t.method).to_owned();
        self.statistic = statistic;
        self.p = p_value(t.p_value);
        self.p_raw = t.p_value.to_string();
        self.note = zeros_note(t.n_zeros);
    }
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
        let t = declared_test(&values, users, &c.model, &c.against, c.alternative);
        let mean_diff = t
            .paired
            .mean_difference()
            .map_or_else(dash, |d| fixed(d, 3));
        let (alternative, sign) = alternative_name(c.alternative);
        let test = match t.result {
            Err(EvalError::NoPairs { .. }) => Err(format!(
                "no user has both a {} and a {} value of {} at offset {}",
                c.model, c.against, c.metric, c.offset
            )),
            r => r.map_err(|e| e.to_string()),
        };
        ps.push(test.as_ref().ok().map(|t| t.p_value));
        let mut cells = TestCells::new(t.paired.len(), mean_diff);
        match test {
            Ok(r) => cells.ran(
                &r,
                statistic_text(c.alternative, r.statistic),
                &t.paired.x,
                &t.paired.y,
            ),
            Err(why) => cells.note = format!("{why}; counted as p = 1 in the Holm family"),
        }
        rows.push(DeclaredRow {
            model: c.model.clone(),
            against: c.against.clone(),
            alternative,
            sign,
            metric: c.metric.clone(),
            offset: c.offset,
            test: cells,
            p_holm: String::new(),
            p_holm_raw: String::new(),
            status: if c.is_declared() {
                "declared"
            } else {
                "exploratory"
            },
            status_detail: crate::input::ClaimState::detail_of(c.claim.as_ref()),
        });
    }
    // The family is the declared set: a test that could not be computed still counts, as p = 1,
    // so that a missing result never makes the others look stronger.
    let adjusted =
        holm_declared(&ps).map_err(|e| ReportError::invalid("comparisons", e.to_string()))?;
    for (row, a) in rows.iter_mut().zip(adjusted) {
        row.p_holm = p_value(a);
        row.p_holm_raw = a.to_string();
    }
    Ok(rows)
}

/// Per-user table (seed means), the seed spread, and the tests: the declared comparisons and,
/// for every other pair of models, an exploratory two-sided test.
#[allow(clippy::type_complexity)]
pub(super) fn user_table(
    data: &ExperimentData,
    models: &[String],
) -> Result<(
    Option<UserTable>,
    Vec<DeclaredRow>,
    Vec<ExploratoryRow>,
    Option<SeedSpread>,
)> {
    let per = auroc_per_seed(&data.user_auroc)?;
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
            let (mean, ci) = proportion_mean_and_ci(&values, |v| fixed(v, 3));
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
            let pairs = paired_by_user(&scores, &users, a, b);
            let Some(mean_diff) = pairs.mean_difference() else {
                continue;
            };
            let mut cells = TestCells::new(pairs.len(), fixed(mean_diff, 3));
            match wilcoxon(&pairs.x, &pairs.y, &WilcoxonOptions::default()) {
                Ok(t) => cells.ran(&t, format_rank(t.statistic), &pairs.x, &pairs.y),
                Err(e) => cells.note = e.to_string(),
            }
            exploratory.push(ExploratoryRow {
                a: a.clone(),
                b: b.clone(),
                test: cells,
                p_holm: String::new(),
            });
        }
    }
    // Holm over the pairs shown (a pair whose test could not run counts as p = 1).
    let ps: Vec<Option<f64>> = exploratory
        .iter()
        .map(|r| r.test.p_raw.parse::<f64>().ok())
        .collect();
    if exploratory.len() > 1
        && let Ok(adjusted) = holm_declared(&ps)
    {
        for (row, a) in exploratory.iter_mut().zip(adjusted) {
            row.p_holm = p_value(a);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input::{DeclaredComparison, UserScore};
    use gaitcast_eval::Alternative;

    fn data(tcn: &[f64], rf: &[f64], declared: &[(&str, &str)]) -> ExperimentData {
        let score = |model: &str, u: usize, auroc: f64| UserScore {
            model: model.into(),
            user: format!("u{u}"),
            auroc,
            seed: None,
        };
        let mut user_auroc: Vec<UserScore> = tcn
            .iter()
            .enumerate()
            .map(|(u, a)| score("tcn", u, *a))
            .collect();
        user_auroc.extend(rf.iter().enumerate().map(|(u, a)| score("rf", u, *a)));
        ExperimentData {
            user_auroc,
            comparisons: declared
                .iter()
                .map(|(model, against)| DeclaredComparison {
                    model: (*model).into(),
                    against: (*against).into(),
                    alternative: Alternative::Greater,
                    metric: "auroc".into(),
                    offset: 0,
                    claim: None,
                })
                .collect(),
            ..Default::default()
        }
    }

    fn models() -> Vec<String> {
        vec!["tcn".into(), "rf".into()]
    }

    #[test]
    fn a_declared_test_that_ran_and_one_that_could_not() {
        let tcn = [0.96, 0.97, 0.95, 0.98, 0.93];
        let rf = [0.92, 0.90, 0.94, 0.93, 0.91];
        let d = data(&tcn, &rf, &[("tcn", "rf"), ("tcn", "transformer")]);
        let (table, declared, exploratory, spread) = user_table(&d, &models()).expect("valid");
        assert!(table.is_some() && spread.is_none());
        // The declared pair is not tested again as exploratory.
        assert!(exploratory.is_empty());
        let [ran, missing] = declared.as_slice() else {
            panic!("two declared rows");
        };
        assert_eq!((ran.test.n_users, ran.test.n.as_str()), (5, "5"));
        assert_eq!(ran.test.statistic, "W+ = 15");
        assert_eq!(ran.test.method, "exact");
        assert_eq!(ran.test.p, "0.0312");
        assert_eq!(ran.test.mean_diff, "0.038");
        assert!(ran.test.note.is_empty());
        // Holm over two, the missing one counted as p = 1.
        assert_eq!(ran.p_holm, "0.0625");
        assert_eq!(missing.test.n_users, 0);
        assert_eq!(
            (
                missing.test.n.as_str(),
                missing.test.p.as_str(),
                missing.test.statistic.as_str()
            ),
            ("\u{2014}", "\u{2014}", "\u{2014}")
        );
        assert!(missing.test.method.is_empty() && missing.test.p_raw.is_empty());
        assert!(
            missing
                .test
                .note
                .contains("no user has both a tcn and a transformer value")
                && missing
                    .test
                    .note
                    .ends_with("counted as p = 1 in the Holm family"),
            "{}",
            missing.test.note
        );
        assert_eq!(missing.p_holm, "1.0000");
    }

    #[test]
    fn undeclared_pairs_are_exploratory_and_two_sided() {
        let d = data(&[0.9, 0.8, 0.7], &[0.9, 0.7, 0.6], &[]);
        let (_, declared, exploratory, _) = user_table(&d, &models()).expect("valid");
        assert!(declared.is_empty());
        let [row] = exploratory.as_slice() else {
            panic!("one pair");
        };
        assert_eq!(
            (row.a.as_str(), row.b.as_str(), row.test.n_users),
            ("tcn", "rf", 3)
        );
        // The tied user is dropped from the ranks and said so.
        assert_eq!(row.test.n, "2");
        assert_eq!(row.test.note, "1 tied user(s) dropped");
        assert!(!row.test.p_raw.is_empty());
    }

    #[test]
    fn ranks_print_as_integers_when_whole() {
        assert_eq!(format_rank(15.0), "15");
        assert_eq!(format_rank(7.5), "7.5");
    }
}
