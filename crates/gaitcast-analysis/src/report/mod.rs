//! Gathering an experiment's report from the registry alone: SQL over the views, the dataset
//! for the timeline's signals, and the stored model of one run for its target-window
//! probabilities. The renderer (gaitcast-report) never sees DuckDB.

use crate::error::AnalysisError;
use gaitcast_data::{Dataset, Label};
use gaitcast_eval::LabelCells;
use gaitcast_layout::RegistryLayout;
use gaitcast_registry::{QueryResult, Registry, Value};
use gaitcast_report::{
    ClassCount, ConfusionCell, CurveKind, CurvePoint, DayRun, DeclaredComparison, ExperimentData,
    FitFlag, IndexEntry, MetricScore, PseudoLabelDay, RunInfo, Signal, SuitLagRow,
    SuitTransitionRow, SuitUserRow, Timeline, TrainPoint, UserScore, WindowProbs,
};
use std::collections::BTreeMap;
use std::path::Path;

/// Runs `sql` with its `?` placeholders bound to `params` in order: names (of experiments,
/// datasets, metrics, models) reach the SQL as parameters, never spliced into its text.
fn q(reg: &Registry, sql: &str, params: &[&str]) -> Result<QueryResult, AnalysisError> {
    Ok(reg.query_with(sql, params)?)
}

/// The rows of the experiment's own dataset (bound to one parameter, the dataset's name);
/// rows written before the column existed have no dataset and count as the experiment's own.
const OWN: &str = "(dataset IS NULL OR dataset = ?)";

/// One result row, read by column: the one place where the report turns SQL values into the
/// fields of the report's input structs. Every reader gives `None` for NULL (and for a value of
/// another type), so a mapping says with `?` which columns a row cannot do without.
#[derive(Clone, Copy)]
struct Row<'a>(&'a [Value]);

impl Row<'_> {
    fn value(&self, i: usize) -> &Value {
        self.0.get(i).unwrap_or(&Value::Null)
    }
    fn text(&self, i: usize) -> Option<String> {
        self.value(i).as_str().map(str::to_string)
    }
    fn int(&self, i: usize) -> Option<i64> {
        self.value(i).as_i64()
    }
    fn float(&self, i: usize) -> Option<f64> {
        self.value(i).as_f64()
    }
    /// A seed: an integer column read as the unsigned seed the runner wrote.
    fn seed(&self, i: usize) -> Option<u64> {
        self.int(i).map(|v| v as u64)
    }
    /// A count: an integer, or a float where DuckDB widened a `sum` beyond 64 bits; never
    /// negative.
    fn count(&self, i: usize) -> Option<u64> {
        let v = self.value(i);
        v.as_i64()
            .or(v.as_f64().map(|f| f as i64))
            .map(|c| c.max(0) as u64)
    }
    /// A DuckDB list of numbers, which comes back as text like `[0.9, 0.8]`.
    fn floats(&self, i: usize) -> Vec<f64> {
        list_f64(self.value(i))
    }
}

/// Runs `sql` (with `params`, as [`q`]) and maps every row with `f`; a row that `f` maps to `None` (a NULL where the
/// report needs a value) is left out.
fn rows<T>(
    reg: &Registry,
    sql: &str,
    params: &[&str],
    f: impl FnMut(Row<'_>) -> Option<T>,
) -> Result<Vec<T>, AnalysisError> {
    Ok(q(reg, sql, params)?
        .rows
        .iter()
        .map(|r| Row(r))
        .filter_map(f)
        .collect())
}

/// Opens the registry at `registry` for reading, from a snapshot when another process holds
/// it ([`Registry::open_for_reading`]).
pub fn open(registry: &Path) -> Result<Registry, AnalysisError> {
    Ok(Registry::open_for_reading(registry)?)
}

/// The names of the experiments in the registry.
pub fn experiments(reg: &Registry) -> Result<Vec<String>, AnalysisError> {
    rows(
        reg,
        "SELECT name FROM experiments ORDER BY name",
        &[],
        |r| r.text(0),
    )
}

/// Everything the report of `experiment` shows. What the page leaves out and why (a timeline
/// whose model cannot be replayed) goes to `warn`, one sentence each.
pub fn gather(
    root: &Path,
    reg: &Registry,
    experiment: &str,
    warn: &mut dyn FnMut(String),
) -> Result<ExperimentData, AnalysisError> {
    let exp = reg.experiment(experiment)?.ok_or_else(|| {
        AnalysisError::Reference(format!(
            "experiment {experiment} is not in the registry ({})",
            reg.root().display()
        ))
    })?;
    let (runs, runs_q) = run_infos(reg, experiment)?;
    let first = runs_q.rows.first().map(|r| Row(r));
    let code_version = first.and_then(|r| r.text(11)).unwrap_or_default();
    let dataset_path = first.and_then(|r| r.text(12)).unwrap_or_default();
    let fingerprint = first.and_then(|r| r.text(13)).unwrap_or_default();
    let dataset = Dataset::open(root.join(&dataset_path)).ok();
    let rate_hz = dataset.as_ref().map_or(30.0, |d| d.manifest.rate_hz);
    let synthetic = dataset
        .as_ref()
        .is_some_and(|d| d.manifest.source.synthetic);
    // Rows are keyed by (dataset, user): the experiment's own users are those of its dataset
    // (rows written before the column existed have none); a test-dataset's users are shown
    // apart, as external validation.
    let primary = dataset.as_ref().map_or_else(
        || {
            std::path::Path::new(&dataset_path)
                .file_name()
                .map(|n| n.to_string_lossy().to_string())
                .unwrap_or_default()
        },
        |d| d.manifest.name.clone(),
    );

    // Per user and seed, offset 0; the renderer averages each user's seeds (the user is the
    // independent unit) and shows the spread over seeds.
    let user_auroc = user_scores(reg, experiment, &primary, true)?;

    // Each claim's standing against the declarations (a registry made before claims were
    // recorded has none: those claims are exploratory).
    let claims = reg.claim_status(experiment).unwrap_or_default();
    let (comparisons, comparisons_note) =
        declared_comparisons(experiment, exp.spec_yaml.as_deref(), &claims);
    let metric_scores = metric_scores(reg, experiment, &primary, &comparisons)?;
    let (not_learned, partial_classes, external_auroc, external_dataset) =
        quality(reg, experiment, &primary)?;

    let offset_curves = offset_curves(reg, experiment, &primary)?;
    // δ has one definition (`Registry::delta`), on the first network's curve drawn here.
    let delta = offset_curves
        .iter()
        .find(|c| c.kind == CurveKind::Model)
        .and_then(|c| reg.delta(experiment, Some(&c.model)).ok())
        .and_then(|d| i32::try_from(d.offset).ok());

    let confusion = confusion(reg, experiment, &primary)?;

    let days = day_runs(reg, experiment)?;

    // The declared tests of the days, from the stored spec (an unparsable one declares none:
    // its note is the comparisons' note).
    let days_tests = days_tests_of(exp.spec_yaml.as_deref(), experiment, &days, &claims);
    let pseudo_labels = pseudo_labels(reg, experiment)?;
    let selection = selection(reg, experiment)?;

    let train_curves: Vec<TrainPoint> = rows(
        reg,
        "SELECT r.model, l.run_id, l.epoch, l.train_loss, l.val_loss FROM experiment_runs e JOIN train_log l USING (run_id) \
             JOIN runs r USING (run_id) WHERE e.experiment = ? AND r.arch <> 'random-forest' AND l.epoch < 1000 \
             AND isfinite(l.train_loss) ORDER BY r.model, l.run_id, l.epoch",
        &[experiment],
        |r| {
            Some(TrainPoint {
                model: r.text(0)?,
                run_id: r.text(1)?,
                epoch: r.int(2)? as u32,
                train_loss: r.float(3)?,
                val_loss: r.float(4),
            })
        },
    )?;

    let suit::Suit {
        users: suit,
        transitions: suit_transitions,
        lags: suit_lags,
    } = suit(reg, experiment)?;

    // The timeline is an illustration: a run whose model cannot be replayed leaves it out, and
    // says why.
    let timeline = dataset
        .as_ref()
        .and_then(|ds| timeline_or_warn(reg, experiment, &runs, ds, warn));
    Ok(ExperimentData {
        name: experiment.to_string(),
        description: None,
        spec_yaml: exp.spec_yaml.unwrap_or_default(),
        code_version,
        dataset: dataset_path,
        dataset_fingerprint: fingerprint,
        synthetic,
        generated_at: None,
        classes: vec!["SA".into(), "LG".into(), "SD".into()],
        runs,
        user_auroc,
        metric_scores,
        comparisons,
        comparisons_note,
        offset_curves,
        rate_hz,
        delta,
        confusion,
        timeline,
        days,
        days_tests,
        pseudo_labels,
        selection,
        train_curves,
        suit,
        suit_transitions,
        suit_lags,
        not_learned,
        partial_classes,
        external_auroc,
        external_dataset,
    })
}

/// What each arm added per day, from the `pseudo_labels` rows of the experiment's done runs.
fn pseudo_labels(reg: &Registry, experiment: &str) -> Result<Vec<PseudoLabelDay>, AnalysisError> {
    let cells: Vec<(String, i64, String, String, String, i64)> = rows(
        reg,
        "SELECT p.arm, p.\"day\", p.\"user\", p.truth, p.label, sum(p.count)::BIGINT \
             FROM experiment_runs e JOIN pseudo_labels p USING (run_id) JOIN runs r USING (run_id) \
             WHERE e.experiment = ? AND r.status = 'done' \
             GROUP BY ALL ORDER BY ALL",
        &[experiment],
        |r| {
            Some((
                r.text(0)?,
                r.int(1)?,
                r.text(2)?,
                r.text(3)?,
                r.text(4)?,
                r.count(5)? as i64,
            ))
        },
    )?;
    // (arm, day) → user → the cells of the labels added to that user's runs
    let mut by: BTreeMap<(String, i64), BTreeMap<String, LabelCells>> = BTreeMap::new();
    for (arm, day, user, truth, label, count) in cells {
        let (Some(t), Some(l)) = (LabelCells::index_of(&truth), LabelCells::index_of(&label))
        else {
            continue;
        };
        by.entry((arm, day)).or_default().entry(user).or_default().0[t][l] += count;
    }
    let mut out = Vec::new();
    for ((arm, day), users) in by {
        let mut total = LabelCells::default();
        for c in users.values() {
            total.add(c);
        }
        // Each user's runs pooled, then the mean over users.
        let accuracies: Vec<f64> = users.values().filter_map(LabelCells::accuracy).collect();
        out.push(PseudoLabelDay {
            arm,
            day,
            users: users.len(),
            accuracy: (!accuracies.is_empty())
                .then(|| accuracies.iter().sum::<f64>() / accuracies.len() as f64),
            accuracy_min: accuracies.iter().copied().reduce(f64::min),
            accuracy_max: accuracies.iter().copied().reduce(f64::max),
            without_truth: total.without_truth(),
            coverage: (total.total() > 0).then(|| total.coverage()),
            counts: total.0.iter().map(|r| r.to_vec()).collect(),
        });
    }
    Ok(out)
}

type Quality = (
    Vec<FitFlag>,
    Vec<ClassCount>,
    Vec<UserScore>,
    Option<String>,
);

/// The fit check's flags, the macro AUROCs over fewer than three classes, and the external
/// validation scores of `experiment`.
fn quality(reg: &Registry, experiment: &str, primary: &str) -> Result<Quality, AnalysisError> {
    let flags = rows(
        reg,
        "SELECT model, fold, seed, \"day\", reasons FROM experiment_fits WHERE experiment = ? \
             AND NOT learned ORDER BY model, fold, seed, \"day\"",
        &[experiment],
        |r| {
            Some(FitFlag {
                model: r.text(0)?,
                fold: r.text(1),
                seed: r.seed(2),
                day: r.int(3).unwrap_or(0),
                reasons: r.text(4).unwrap_or_default(),
            })
        },
    )?;
    let partial = rows(
        reg,
        &format!(
            "SELECT model, \"user\", seed, n_classes, value FROM experiment_metrics WHERE experiment = ? \
             AND metric = 'auroc' AND class = 'macro' AND \"offset\" = 0 AND status = 'done' AND {OWN} \
             AND n_classes < 3 ORDER BY model, \"user\", seed"
        ),
        &[experiment, primary],
        |r| {
            Some(ClassCount {
                model: r.text(0)?,
                user: r.text(1)?,
                seed: r.seed(2),
                n_classes: r.int(3)?,
                auroc: r.float(4),
            })
        },
    )?;
    let external = user_scores(reg, experiment, primary, false)?;
    let external_dataset = rows(
        reg,
        &format!(
            "SELECT any_value(dataset) FROM experiment_metrics WHERE experiment = ? AND NOT {OWN}"
        ),
        &[experiment, primary],
        |r| r.text(0),
    )?
    .into_iter()
    .next();
    Ok((flags, partial, external, external_dataset))
}

/// Macro AUROC at offset 0 per model, user and seed of `experiment`: on the users of its own
/// dataset `primary` (`own`), or on every other dataset's (external validation).
fn user_scores(
    reg: &Registry,
    experiment: &str,
    primary: &str,
    own: bool,
) -> Result<Vec<UserScore>, AnalysisError> {
    let filter = if own {
        OWN.to_owned()
    } else {
        format!("NOT {OWN}")
    };
    rows(
        reg,
        &format!(
            "SELECT model, \"user\", seed, avg(value) FROM experiment_metrics WHERE experiment = ? \
             AND metric = 'auroc' AND class = 'macro' AND \"offset\" = 0 AND status = 'done' \
             AND {filter} AND value IS NOT NULL GROUP BY model, \"user\", seed \
             ORDER BY model, \"user\", seed"
        ),
        &[experiment, primary],
        |r| {
            Some(UserScore {
                model: r.text(0)?,
                user: r.text(1)?,
                seed: r.seed(2),
                auroc: r.float(3)?,
            })
        },
    )
}

/// The comparisons declared in the experiment's spec, read from the spec text the registry
/// stored when the experiment was added (so the report needs no file outside the registry), and
/// a note when they cannot be read: the tests are then all exploratory.
/// The standing of the claim `key` among `claims`, as the report shows it.
fn claim_state(
    claims: &[gaitcast_registry::ClaimStatus],
    key: &str,
) -> Option<gaitcast_report::ClaimState> {
    claims
        .iter()
        .find(|s| s.claim == key)
        .map(|s| gaitcast_report::ClaimState {
            declared: s.is_declared(),
            detail: s.describe(),
        })
}

/// The stored spec's comparisons, each with its standing among `claims`.
fn declared_comparisons(
    experiment: &str,
    spec_yaml: Option<&str>,
    claims: &[gaitcast_registry::ClaimStatus],
) -> (Vec<DeclaredComparison>, Option<String>) {
    let Some(yaml) = spec_yaml.filter(|y| !y.trim().is_empty()) else {
        return (
            Vec::new(),
            Some(format!(
                "The registry holds no spec text for {experiment}, so no comparison was declared: every test below is exploratory."
            )),
        );
    };
    match gaitcast_spec::Spec::parse(yaml, &format!("registry:{experiment}.yaml")) {
        Ok(spec) => (
            spec.comparisons()
                .iter()
                .map(|c| DeclaredComparison {
                    model: c.model.clone(),
                    against: c.against.clone(),
                    alternative: match c.alternative {
                        gaitcast_spec::Alternative::Greater => gaitcast_eval::Alternative::Greater,
                        gaitcast_spec::Alternative::Less => gaitcast_eval::Alternative::Less,
                        gaitcast_spec::Alternative::TwoSided => {
                            gaitcast_eval::Alternative::TwoSided
                        }
                    },
                    metric: c.metric.name().to_string(),
                    offset: c.offset as i32,
                    claim: claim_state(claims, &gaitcast_spec::claims::comparison_claim(c)),
                })
                .collect(),
            None,
        ),
        Err(e) => (
            Vec::new(),
            Some(format!(
                "The stored spec of {experiment} does not parse with this code ({e}), so its declared comparisons are unknown: every test below is exploratory."
            )),
        ),
    }
}

/// Per-user, per-seed values of the metrics and offsets that declared comparisons name other
/// than AUROC at offset 0 (which `user_auroc` already holds).
fn metric_scores(
    reg: &Registry,
    experiment: &str,
    primary: &str,
    comparisons: &[DeclaredComparison],
) -> Result<Vec<MetricScore>, AnalysisError> {
    let mut wanted: Vec<(&str, i32)> = comparisons
        .iter()
        .filter(|c| !(c.metric == "auroc" && c.offset == 0))
        .map(|c| (c.metric.as_str(), c.offset))
        .collect();
    wanted.sort_unstable();
    wanted.dedup();
    let mut out = Vec::new();
    for (metric, offset) in wanted {
        out.extend(rows(
            reg,
            &format!(
                "SELECT model, \"user\", seed, avg(value) FROM experiment_metrics WHERE experiment = ? \
                 AND metric = ? AND class = 'macro' AND \"offset\" = {offset} AND status = 'done' AND {OWN} \
                 GROUP BY model, \"user\", seed ORDER BY model, \"user\", seed"
            ),
            &[experiment, metric, primary],
            |r| {
                Some(MetricScore {
                    model: r.text(0)?,
                    user: r.text(1)?,
                    seed: r.seed(2),
                    metric: metric.to_string(),
                    offset,
                    value: r.float(3)?,
                })
            },
        )?);
    }
    Ok(out)
}

/// The declared tests of the days, from the stored spec (an unparsable one declares none: its
/// note is the comparisons' note), each with its claim's standing.
fn days_tests_of(
    spec_yaml: Option<&str>,
    experiment: &str,
    days: &[DayRun],
    claims: &[gaitcast_registry::ClaimStatus],
) -> Vec<gaitcast_report::DaysTestResult> {
    let mut out = spec_yaml
        .and_then(|y| gaitcast_spec::Spec::parse(y, &format!("registry:{experiment}.yaml")).ok())
        .and_then(|spec| {
            spec.days_tests()
                .map(|t| crate::days_tests::days_tests(t, days))
        })
        .unwrap_or_default();
    for t in &mut out {
        t.claim = claim_state(claims, &t.claim_key);
    }
    out
}

/// The timeline is an illustration: a run whose model cannot be replayed leaves it out, and
/// `warn` says why.
fn timeline_or_warn(
    reg: &Registry,
    experiment: &str,
    runs: &[RunInfo],
    ds: &Dataset,
    warn: &mut dyn FnMut(String),
) -> Option<gaitcast_report::Timeline> {
    match timeline(reg.root(), runs, ds) {
        Ok(t) => t,
        Err(e) => {
            warn(format!("report {experiment}: no timeline: {e}"));
            None
        }
    }
}

/// The recipe selection's scores: per model, outer user and candidate, the inner AUROC and
/// whether it was chosen.
fn selection(
    reg: &Registry,
    experiment: &str,
) -> Result<Vec<gaitcast_report::SelectionScore>, AnalysisError> {
    rows(
        reg,
        "SELECT r.model, r.\"user\", s.candidate, any_value(s.recipe), avg(s.auroc), bool_or(s.chosen) \
             FROM experiment_runs e JOIN selection s USING (run_id) JOIN runs r USING (run_id) \
             WHERE e.experiment = ? AND r.status = 'done' GROUP BY ALL ORDER BY ALL",
        &[experiment],
        |r| {
            Some(gaitcast_report::SelectionScore {
                model: r.text(0)?,
                user: r.text(1)?,
                candidate: r.int(2)?,
                recipe: r.text(3).unwrap_or_default(),
                mean_auroc: r.float(4),
                chosen: matches!(r.value(5), Value::Bool(true)),
            })
        },
    )
}

/// The AUROC-vs-offset curves: per model and offset, the mean over users of the per-user
/// (seed-averaged) AUROC with a 95 % logit interval; the repeat baselines as their own curves.
fn offset_curves(
    reg: &Registry,
    experiment: &str,
    primary: &str,
) -> Result<Vec<CurvePoint>, AnalysisError> {
    let curve_rows = q(
        reg,
        &format!(
            "SELECT model, metric, \"offset\", list(v) FROM (SELECT model, metric, \"offset\", \"user\", avg(value) AS v \
         FROM experiment_metrics WHERE experiment = ? AND class = 'macro' AND status = 'done' AND {OWN} \
         AND metric IN ('auroc', 'auroc_repeat') GROUP BY ALL) GROUP BY model, metric, \"offset\" \
         ORDER BY model, metric, \"offset\""
        ),
        &[experiment, primary],
    )?;
    let mut offset_curves = Vec::new();
    let mut model_offsets: BTreeMap<String, usize> = BTreeMap::new();
    for r in curve_rows.rows.iter().map(|r| Row(r)) {
        if r.text(1).as_deref() == Some("auroc") {
            *model_offsets
                .entry(r.text(0).unwrap_or_default())
                .or_default() += 1;
        }
    }
    for r in curve_rows.rows.iter().map(|r| Row(r)) {
        let (Some(model), Some(metric), Some(offset)) = (r.text(0), r.text(1), r.int(2)) else {
            continue;
        };
        let values: Vec<f64> = r.floats(3);
        if values.is_empty() {
            continue;
        }
        let kind = if metric == "auroc" {
            CurveKind::Model
        } else {
            CurveKind::Repeat
        };
        // A current-time-only model (the forest) has a one-point "curve": only its repeat is drawn.
        if kind == CurveKind::Model && model_offsets.get(&model).copied().unwrap_or(0) < 2 {
            continue;
        }
        let ci = gaitcast_eval::logit_mean_ci(&values, 0.95).ok();
        offset_curves.push(CurvePoint {
            model,
            offset: offset as i32,
            auroc: values.iter().sum::<f64>() / values.len() as f64,
            kind,
            ci_low: ci.as_ref().map(|c| c.lower),
            ci_high: ci.as_ref().map(|c| c.upper),
        });
    }
    Ok(offset_curves)
}

/// The confusion matrices at k, summed over each model's runs.
fn confusion(
    reg: &Registry,
    experiment: &str,
    primary: &str,
) -> Result<Vec<ConfusionCell>, AnalysisError> {
    rows(
        reg,
        "SELECT r.model, c.truth, c.predicted, sum(c.count) FROM experiment_runs e JOIN confusion c USING (run_id) \
         JOIN runs r USING (run_id) WHERE e.experiment = ? AND c.\"offset\" = 0 \
         AND (c.dataset IS NULL OR c.dataset = ?) GROUP BY ALL ORDER BY ALL",
        &[experiment, primary],
        |r| {
            Some(ConfusionCell {
                model: r.text(0)?,
                truth: r.text(1)?,
                predicted: r.text(2)?,
                count: r.count(3)?,
            })
        },
    )
}

/// Every run's AUROC per self-labelling day: the renderer averages each user's orderings and
/// seeds before the mean and interval over users.
fn day_runs(reg: &Registry, experiment: &str) -> Result<Vec<DayRun>, AnalysisError> {
    rows(
        reg,
        "SELECT model, arm, \"day\", \"user\", ordering, seed, auroc, n_classes FROM experiment_days \
         WHERE experiment = ? AND auroc IS NOT NULL AND status = 'done' \
         ORDER BY arm, \"day\", model, \"user\", ordering, seed",
        &[experiment],
        |r| {
            Some(DayRun {
                model: r.text(0).unwrap_or_default(),
                arm: r.text(1)?,
                day: r.int(2)?,
                user: r.text(3)?,
                ordering: r.int(4),
                seed: r.seed(5),
                auroc: r.float(6)?,
                n_classes: r.int(7),
            })
        },
    )
}

fn list_f64(v: &Value) -> Vec<f64> {
    // DuckDB lists come back as text like "[0.9, 0.8]".
    v.as_str()
        .map(|t| {
            t.trim_matches(|c| c == '[' || c == ']')
                .split(',')
                .filter_map(|x| x.trim().parse().ok())
                .collect()
        })
        .unwrap_or_default()
}

/// The index page's entry of an experiment.
pub fn index_entry(data: &ExperimentData) -> IndexEntry {
    let models: Vec<String> = {
        let mut m: Vec<String> = data.runs.iter().map(|r| r.model.clone()).collect();
        m.sort();
        m.dedup();
        m
    };
    // Each user's seeds first, then the mean over users, as the page does.
    let mut per_user: BTreeMap<(&str, &str), (f64, usize)> = BTreeMap::new();
    for u in data.user_auroc.iter().filter(|u| u.auroc.is_finite()) {
        let e = per_user
            .entry((u.model.as_str(), u.user.as_str()))
            .or_default();
        e.0 += u.auroc;
        e.1 += 1;
    }
    let mut means: BTreeMap<&str, (f64, usize)> = BTreeMap::new();
    for ((model, _), (sum, n)) in &per_user {
        let e = means.entry(model).or_default();
        e.0 += sum / *n as f64;
        e.1 += 1;
    }
    let headline = (!means.is_empty()).then(|| {
        means
            .iter()
            .map(|(m, (s, n))| format!("{m} {:.3}", s / *n as f64))
            .collect::<Vec<_>>()
            .join(", ")
            + " (mean AUROC at k)"
    });
    IndexEntry {
        name: data.name.clone(),
        href: format!("{}/index.html", data.name),
        description: data.description.clone(),
        dataset: data.dataset.clone(),
        code_version: data.code_version.clone(),
        synthetic: data.synthetic,
        models,
        n_runs: data.runs.len(),
        n_failed: data.runs.iter().filter(|r| r.status != "done").count(),
        headline,
        generated_at: None,
    }
}

/// The experiment's runs as the page lists them, with their system figures, and the query's rows
/// (the first run's code version and dataset head the page).
fn run_infos(
    reg: &Registry,
    experiment: &str,
) -> Result<(Vec<RunInfo>, QueryResult), AnalysisError> {
    let runs_q = q(
        reg,
        "SELECT r.run_id, r.model, r.arch, r.fold, r.\"user\", r.seed, r.arm, r.day, r.status, r.error, r.wall_s, \
             r.code_version, r.dataset, r.dataset_fingerprint, y.cpu_s, y.peak_rss_mb, y.shared_runs, y.host \
             FROM experiment_runs e JOIN runs r USING (run_id) LEFT JOIN run_system y USING (run_id) \
             WHERE e.experiment = ? ORDER BY r.model, r.fold, r.seed, r.arm",
        &[experiment],
    )?;
    let runs: Vec<RunInfo> = runs_q
        .rows
        .iter()
        .map(|r| {
            let r = Row(r);
            RunInfo {
                run_id: r.text(0).unwrap_or_default(),
                model: r.text(1).unwrap_or_default(),
                arch: r.text(2).unwrap_or_default(),
                fold: r.text(3),
                user: r.text(4),
                seed: r.seed(5),
                arm: r.text(6),
                day: r.int(7),
                status: r.text(8).unwrap_or_default(),
                error: r.text(9),
                wall_s: r.float(10),
                cpu_s: r.float(14),
                peak_rss_mb: r.float(15),
                shared_runs: r.int(16).and_then(|n| u32::try_from(n).ok()),
                host: r.text(17),
            }
        })
        .collect();
    Ok((runs, runs_q))
}

mod suit;
mod timeline;
use suit::suit;
use timeline::timeline;

#[cfg(test)]
mod tests;
