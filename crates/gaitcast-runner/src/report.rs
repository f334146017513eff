//! Gathering an experiment's report from the registry alone: SQL over the views, the dataset
//! for the timeline's signals, and the stored model of one run for its target-window
//! probabilities. The renderer (gaitcast-report) never sees DuckDB.

use crate::error::RunnerError;
use crate::runner::Workspace;
use gaitcast_data::{Dataset, Label};
use gaitcast_registry::{QueryResult, Registry, Value};
use gaitcast_report::{
    ClassCount, ConfusionCell, CurveKind, CurvePoint, DayRun, DeclaredComparison, ExperimentData,
    FitFlag, IndexEntry, MetricScore, RunInfo, Signal, SuitUserRow, Timeline, TrainPoint,
    UserScore, WindowProbs,
};
use std::collections::BTreeMap;

fn q(reg: &Registry, sql: &str) -> Result<QueryResult, RunnerError> {
    Ok(reg.query(sql)?)
}

fn s(v: &Value) -> Option<String> {
    v.as_str().map(str::to_string)
}

fn lit(text: &str) -> String {
    format!("'{}'", text.replace('\'', "''"))
}

/// Opens the registry for reading, from a snapshot when another process holds it.
pub fn open(ws: &Workspace) -> Result<Registry, RunnerError> {
    match Registry::open_read_only(&ws.registry) {
        Ok(r) => Ok(r),
        Err(gaitcast_registry::RegistryError::Locked { .. }) => {
            Ok(Registry::snapshot(&ws.registry)?.0)
        }
        Err(e) => Err(e.into()),
    }
}

/// The names of the experiments in the registry.
pub fn experiments(reg: &Registry) -> Result<Vec<String>, RunnerError> {
    Ok(q(reg, "SELECT name FROM experiments ORDER BY name")?
        .rows
        .iter()
        .filter_map(|r| s(&r[0]))
        .collect())
}

/// Everything the report of `experiment` shows.
pub fn gather(
    ws: &Workspace,
    reg: &Registry,
    experiment: &str,
) -> Result<ExperimentData, RunnerError> {
    let e = lit(experiment);
    let exp = reg.experiment(experiment)?.ok_or_else(|| {
        RunnerError::Plan(format!(
            "experiment {experiment} is not in the registry ({})",
            ws.registry.display()
        ))
    })?;
    let runs_q = q(
        reg,
        &format!(
            "SELECT r.run_id, r.model, r.arch, r.fold, r.\"user\", r.seed, r.arm, r.day, r.status, r.error, r.wall_s, \
             r.code_version, r.dataset, r.dataset_fingerprint FROM experiment_runs e JOIN runs r USING (run_id) \
             WHERE e.experiment = {e} ORDER BY r.model, r.fold, r.seed, r.arm"
        ),
    )?;
    let runs: Vec<RunInfo> = runs_q
        .rows
        .iter()
        .map(|r| RunInfo {
            run_id: s(&r[0]).unwrap_or_default(),
            model: s(&r[1]).unwrap_or_default(),
            arch: s(&r[2]).unwrap_or_default(),
            fold: s(&r[3]),
            user: s(&r[4]),
            seed: r[5].as_i64().map(|v| v as u64),
            arm: s(&r[6]),
            day: r[7].as_i64(),
            status: s(&r[8]).unwrap_or_default(),
            error: s(&r[9]),
            wall_s: r[10].as_f64(),
        })
        .collect();
    let first = runs_q.rows.first();
    let code_version = first.and_then(|r| s(&r[11])).unwrap_or_default();
    let dataset_path = first.and_then(|r| s(&r[12])).unwrap_or_default();
    let fingerprint = first.and_then(|r| s(&r[13])).unwrap_or_default();
    let dataset = Dataset::open(ws.root.join(&dataset_path)).ok();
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
    let own = format!("(dataset IS NULL OR dataset = {})", lit(&primary));

    // Per user and seed, offset 0; the renderer averages each user's seeds (the user is the
    // independent unit) and shows the spread over seeds.
    let user_auroc = user_scores(reg, experiment, &own)?;

    let (comparisons, comparisons_note) =
        declared_comparisons(experiment, exp.spec_yaml.as_deref());
    let metric_scores = metric_scores(reg, experiment, &own, &comparisons)?;
    let (not_learned, partial_classes, external_auroc, external_dataset) =
        quality(reg, experiment, &own)?;

    // Curves: mean over users of the per-user (seed-averaged) AUROC, with a 95 % interval.
    let curve_rows = q(
        reg,
        &format!(
            "SELECT model, metric, \"offset\", list(v) FROM (SELECT model, metric, \"offset\", \"user\", avg(value) AS v \
             FROM experiment_metrics WHERE experiment = {e} AND class = 'macro' AND status = 'done' AND {own} \
             AND metric IN ('auroc', 'auroc_repeat') GROUP BY ALL) GROUP BY model, metric, \"offset\" \
             ORDER BY model, metric, \"offset\""
        ),
    )?;
    let mut offset_curves = Vec::new();
    let mut model_offsets: BTreeMap<String, usize> = BTreeMap::new();
    for r in &curve_rows.rows {
        if s(&r[1]).as_deref() == Some("auroc") {
            *model_offsets
                .entry(s(&r[0]).unwrap_or_default())
                .or_default() += 1;
        }
    }
    for r in &curve_rows.rows {
        let (Some(model), Some(metric), Some(offset)) = (s(&r[0]), s(&r[1]), r[2].as_i64()) else {
            continue;
        };
        let values: Vec<f64> = list_f64(&r[3]);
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
        let ci = gaitcast_eval::mean_ci(&values, 0.95).ok();
        offset_curves.push(CurvePoint {
            model,
            offset: offset as i32,
            auroc: values.iter().sum::<f64>() / values.len() as f64,
            kind,
            ci_low: ci.as_ref().map(|c| c.lower),
            ci_high: ci.as_ref().map(|c| c.upper),
        });
    }
    let delta = {
        let first_net = offset_curves
            .iter()
            .find(|c| c.kind == CurveKind::Model)
            .map(|c| c.model.clone());
        first_net.and_then(|m| {
            let pts: Vec<&CurvePoint> = offset_curves
                .iter()
                .filter(|c| c.model == m && c.kind == CurveKind::Model)
                .collect();
            let offsets: Vec<i32> = pts.iter().map(|c| c.offset).collect();
            let curve: Vec<Option<f64>> = pts.iter().map(|c| Some(c.auroc)).collect();
            gaitcast_eval::select_delta(&offsets, &curve)
                .ok()
                .map(|d| d.offset)
        })
    };

    let confusion: Vec<ConfusionCell> = q(
        reg,
        &format!(
            "SELECT r.model, c.truth, c.predicted, sum(c.count) FROM experiment_runs e JOIN confusion c USING (run_id) \
             JOIN runs r USING (run_id) WHERE e.experiment = {e} AND c.\"offset\" = 0 \
             AND (c.dataset IS NULL OR c.dataset = {}) GROUP BY ALL ORDER BY ALL",
            lit(&primary)
        ),
    )?
    .rows
    .iter()
    .filter_map(|r| Some(ConfusionCell { model: s(&r[0])?, truth: s(&r[1])?, predicted: s(&r[2])?, count: r[3].as_f64().or(r[3].as_i64().map(|v| v as f64))? as u64 }))
    .collect();

    // Every run's AUROC per day: the renderer averages each user's orderings and seeds before
    // the mean and interval over users.
    let days: Vec<DayRun> = q(
        reg,
        &format!(
            "SELECT model, arm, \"day\", \"user\", ordering, seed, auroc, n_classes FROM experiment_days \
             WHERE experiment = {e} AND auroc IS NOT NULL AND status = 'done' \
             ORDER BY arm, \"day\", model, \"user\", ordering, seed"
        ),
    )?
    .rows
    .iter()
    .filter_map(|r| {
        Some(DayRun {
            model: s(&r[0]).unwrap_or_default(),
            arm: s(&r[1])?,
            day: r[2].as_i64()?,
            user: s(&r[3])?,
            ordering: r[4].as_i64(),
            seed: r[5].as_i64().map(|v| v as u64),
            auroc: r[6].as_f64()?,
            n_classes: r[7].as_i64(),
        })
    })
    .collect();

    let train_curves: Vec<TrainPoint> = q(
        reg,
        &format!(
            "SELECT r.model, l.run_id, l.epoch, l.train_loss, l.val_loss FROM experiment_runs e JOIN train_log l USING (run_id) \
             JOIN runs r USING (run_id) WHERE e.experiment = {e} AND r.arch <> 'random-forest' AND l.epoch < 1000 \
             AND isfinite(l.train_loss) ORDER BY r.model, l.run_id, l.epoch"
        ),
    )?
    .rows
    .iter()
    .filter_map(|r| Some(TrainPoint { model: s(&r[0])?, run_id: s(&r[1])?, epoch: r[2].as_i64()? as u32, train_loss: r[3].as_f64()?, val_loss: r[4].as_f64() }))
    .collect();

    let suit = suit(ws, reg, experiment)?;

    // The timeline is an illustration: a run whose model cannot be replayed leaves it out, and
    // says why.
    let timeline = dataset
        .as_ref()
        .and_then(|ds| match timeline(ws, &runs, ds) {
            Ok(t) => t,
            Err(e) => {
                eprintln!("report {experiment}: no timeline: {e}");
                None
            }
        });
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
        train_curves,
        suit,
        not_learned,
        partial_classes,
        external_auroc,
        external_dataset,
    })
}

type Quality = (
    Vec<FitFlag>,
    Vec<ClassCount>,
    Vec<UserScore>,
    Option<String>,
);

/// The fit check's flags, the macro AUROCs over fewer than three classes, and the external
/// validation scores of `experiment`.
fn quality(reg: &Registry, experiment: &str, own: &str) -> Result<Quality, RunnerError> {
    let e = lit(experiment);
    let flags = q(
        reg,
        &format!(
            "SELECT model, fold, seed, \"day\", reasons FROM experiment_fits WHERE experiment = {e} \
             AND NOT learned ORDER BY model, fold, seed, \"day\""
        ),
    )?
    .rows
    .iter()
    .filter_map(|r| {
        Some(FitFlag {
            model: s(&r[0])?,
            fold: s(&r[1]),
            seed: r[2].as_i64().map(|v| v as u64),
            day: r[3].as_i64().unwrap_or(0),
            reasons: s(&r[4]).unwrap_or_default(),
        })
    })
    .collect();
    let partial = q(
        reg,
        &format!(
            "SELECT model, \"user\", seed, n_classes, value FROM experiment_metrics WHERE experiment = {e} \
             AND metric = 'auroc' AND class = 'macro' AND \"offset\" = 0 AND status = 'done' AND {own} \
             AND n_classes < 3 ORDER BY model, \"user\", seed"
        ),
    )?
    .rows
    .iter()
    .filter_map(|r| {
        Some(ClassCount {
            model: s(&r[0])?,
            user: s(&r[1])?,
            seed: r[2].as_i64().map(|v| v as u64),
            n_classes: r[3].as_i64()?,
            auroc: r[4].as_f64(),
        })
    })
    .collect();
    let external = user_scores(reg, experiment, &format!("NOT {own}"))?;
    let external_dataset = q(
        reg,
        &format!(
            "SELECT any_value(dataset) FROM experiment_metrics WHERE experiment = {e} AND NOT {own}"
        ),
    )?
    .rows
    .first()
    .and_then(|r| s(&r[0]));
    Ok((flags, partial, external, external_dataset))
}

/// Macro AUROC at offset 0 per model, user and seed of `experiment`, over the rows `filter`
/// (an SQL condition) selects.
fn user_scores(
    reg: &Registry,
    experiment: &str,
    filter: &str,
) -> Result<Vec<UserScore>, RunnerError> {
    let e = lit(experiment);
    Ok(q(
        reg,
        &format!(
            "SELECT model, \"user\", seed, avg(value) FROM experiment_metrics WHERE experiment = {e} \
             AND metric = 'auroc' AND class = 'macro' AND \"offset\" = 0 AND status = 'done' \
             AND {filter} AND value IS NOT NULL GROUP BY model, \"user\", seed \
             ORDER BY model, \"user\", seed"
        ),
    )?
    .rows
    .iter()
    .filter_map(|r| {
        Some(UserScore {
            model: s(&r[0])?,
            user: s(&r[1])?,
            seed: r[2].as_i64().map(|v| v as u64),
            auroc: r[3].as_f64()?,
        })
    })
    .collect())
}

/// The comparisons declared in the experiment's spec, read from the spec text the registry
/// stored when the experiment was added (so the report needs no file outside the registry), and
/// a note when they cannot be read: the tests are then all exploratory.
fn declared_comparisons(
    experiment: &str,
    spec_yaml: Option<&str>,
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
    own: &str,
    comparisons: &[DeclaredComparison],
) -> Result<Vec<MetricScore>, RunnerError> {
    let mut wanted: Vec<(&str, i32)> = comparisons
        .iter()
        .filter(|c| !(c.metric == "auroc" && c.offset == 0))
        .map(|c| (c.metric.as_str(), c.offset))
        .collect();
    wanted.sort_unstable();
    wanted.dedup();
    let e = lit(experiment);
    let mut out = Vec::new();
    for (metric, offset) in wanted {
        let rows = q(
            reg,
            &format!(
                "SELECT model, \"user\", seed, avg(value) FROM experiment_metrics WHERE experiment = {e} \
                 AND metric = {} AND class = 'macro' AND \"offset\" = {offset} AND status = 'done' AND {own} \
                 GROUP BY model, \"user\", seed ORDER BY model, \"user\", seed",
                lit(metric)
            ),
        )?;
        out.extend(rows.rows.iter().filter_map(|r| {
            Some(MetricScore {
                model: s(&r[0])?,
                user: s(&r[1])?,
                seed: r[2].as_i64().map(|v| v as u64),
                metric: metric.to_string(),
                offset,
                value: r[3].as_f64()?,
            })
        }));
    }
    Ok(out)
}

/// When an evaluation was written (`created_at` of its `eval.json`), if it says.
fn eval_created_at(ws: &Workspace, eval_id: &str) -> Option<String> {
    let path = ws
        .registry
        .join(crate::suit_eval::SUIT_EVALS_DIR)
        .join(eval_id)
        .join("eval.json");
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(path).ok()?).ok()?;
    json.get("created_at")?.as_str().map(str::to_string)
}

/// The suit evaluations of the experiment's models, per model (its name in `runs`) and held-out
/// user. A model belongs to the experiment when its run is in `experiment_runs` (the views'
/// own `experiment` column is only the run's first experiment). A model evaluated more than
/// once counts with its most recent evaluation (the latest `created_at` of `eval.json`, RFC 3339
/// in UTC so that text order is time order; ties and evaluations without one go to the larger
/// eval id), so a rerun with other pipeline settings replaces the old figures rather than
/// being pooled with them. Several models of one name and user (seeds) are pooled. Empty when
/// none of the experiment's models was evaluated.
fn suit(ws: &Workspace, reg: &Registry, experiment: &str) -> Result<Vec<SuitUserRow>, RunnerError> {
    let e = lit(experiment);
    let pairs = q(
        reg,
        &format!(
            "WITH m AS (SELECT DISTINCT md.model_id, r.model FROM experiment_runs e JOIN models md USING (run_id) \
             JOIN runs r USING (run_id) WHERE e.experiment = {e}), \
             ev AS (SELECT model_id, eval_id FROM suit_steps UNION SELECT model_id, eval_id FROM suit_switches) \
             SELECT m.model_id, m.model, ev.eval_id FROM m JOIN ev USING (model_id) ORDER BY 1, 3"
        ),
    )?;
    // model_id -> (model, eval_id, created_at), the most recent evaluation kept.
    let mut created: BTreeMap<String, Option<String>> = BTreeMap::new();
    let mut pick: BTreeMap<String, (String, String, Option<String>)> = BTreeMap::new();
    for r in &pairs.rows {
        let (Some(model_id), Some(model), Some(eval_id)) = (s(&r[0]), s(&r[1]), s(&r[2])) else {
            continue;
        };
        let at = created
            .entry(eval_id.clone())
            .or_insert_with(|| eval_created_at(ws, &eval_id))
            .clone();
        let newer = pick
            .get(&model_id)
            .is_none_or(|(_, old_id, old_at)| (&at, &eval_id) > (old_at, old_id));
        if newer {
            pick.insert(model_id, (model, eval_id, at));
        }
    }
    if pick.is_empty() {
        return Ok(Vec::new());
    }
    let values = pick
        .iter()
        .map(|(id, (model, eval_id, _))| format!("({}, {}, {})", lit(id), lit(model), lit(eval_id)))
        .collect::<Vec<_>>()
        .join(", ");
    let chosen = format!("(VALUES {values}) AS p(model_id, name, eval_id)");
    let steps = q(
        reg,
        &format!(
            "SELECT p.name, s.\"user\", count(*), count(s.truth), avg(CAST(s.correct AS DOUBLE)), \
             count(DISTINCT s.model_id), min(s.eval_id) FROM suit_steps s JOIN {chosen} USING (model_id, eval_id) \
             GROUP BY ALL ORDER BY 1, 2"
        ),
    )?;
    let switches = q(
        reg,
        &format!(
            "SELECT p.name, w.\"user\", count(*), count(*) FILTER (WHERE NOT w.detected), median(w.latency_s), \
             avg(w.latency_s), count(DISTINCT w.model_id), min(w.eval_id) FROM suit_switches w \
             JOIN {chosen} USING (model_id, eval_id) GROUP BY ALL ORDER BY 1, 2"
        ),
    )?;
    let count = |v: &Value| {
        v.as_i64()
            .or(v.as_f64().map(|f| f as i64))
            .unwrap_or(0)
            .max(0) as u64
    };
    let mut rows: BTreeMap<(String, String), SuitUserRow> = BTreeMap::new();
    for r in &steps.rows {
        let (Some(model), Some(user)) = (s(&r[0]), s(&r[1])) else {
            continue;
        };
        rows.insert(
            (model.clone(), user.clone()),
            SuitUserRow {
                model,
                user,
                steps: count(&r[2]),
                scored: count(&r[3]),
                accuracy: r[4].as_f64(),
                n_models: count(&r[5]),
                eval_id: s(&r[6]),
                ..Default::default()
            },
        );
    }
    for r in &switches.rows {
        let (Some(model), Some(user)) = (s(&r[0]), s(&r[1])) else {
            continue;
        };
        let row = rows
            .entry((model.clone(), user.clone()))
            .or_insert_with(|| SuitUserRow {
                model,
                user,
                eval_id: s(&r[7]),
                ..Default::default()
            });
        row.switches = count(&r[2]);
        row.missed = count(&r[3]);
        row.latency_median_s = r[4].as_f64();
        row.latency_mean_s = r[5].as_f64();
        row.n_models = row.n_models.max(count(&r[6]));
    }
    Ok(rows.into_values().collect())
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

/// The paper's Fig. 6: the first network run's model on its test user's first sequence, over a
/// 14 s span around the first change of walking mode.
fn timeline(
    ws: &Workspace,
    runs: &[RunInfo],
    ds: &Dataset,
) -> Result<Option<Timeline>, RunnerError> {
    let Some(run) = runs.iter().find(|r| {
        r.status == "done" && r.arch != "random-forest" && r.user.is_some() && r.arm.is_none()
    }) else {
        return Ok(None);
    };
    let user = run.user.clone().unwrap_or_default();
    let Some(entry) = ds.manifest.sequences.iter().find(|s| s.user == user) else {
        return Ok(None);
    };
    let seq = ds.load(entry)?;
    let model = gaitcast_models::TrainedModel::load(
        ws.registry.join("runs").join(&run.run_id).join("model"),
    )?;
    let probs = model.predict_sequence(&seq)?;
    let w = model.target_window();
    let width = w.len();
    let half = w.half;
    // Centre on the first labelled mode change.
    let change = (1..seq.len())
        .find(|&i| {
            seq.labels[i] != seq.labels[i - 1]
                && seq.labels[i] != Label::Excluded
                && seq.labels[i - 1] != Label::Excluded
        })
        .unwrap_or(seq.len() / 2);
    let span = (14.0 * seq.rate_hz) as usize;
    let lo = change.saturating_sub(span / 2);
    let hi = (lo + span).min(seq.len());
    let k = change.min(hi.saturating_sub(1)) - lo;
    let estimates = (lo..hi)
        .map(|t| {
            gaitcast_eval::argmax(&probs[(t * width + half) * 3..(t * width + half) * 3 + 3]).ok()
        })
        .collect();
    let kk = lo + k;
    let window = WindowProbs {
        offsets: w.offsets().map(|o| o as i32).collect(),
        probs: (0..width)
            .map(|j| {
                probs[(kk * width + j) * 3..(kk * width + j) * 3 + 3]
                    .iter()
                    .map(|&v| v as f64)
                    .collect()
            })
            .collect(),
    };
    let signals = model
        .meta
        .features
        .iter()
        .filter_map(|f| {
            let col = seq.feature(f)?;
            Some(Signal {
                name: f.clone(),
                unit: Some(if f.contains("velocity") {
                    "deg/s".into()
                } else {
                    "deg".into()
                }),
                values: col[lo..hi].iter().map(|&v| v as f64).collect(),
            })
        })
        .collect();
    Ok(Some(Timeline {
        model: run.model.clone(),
        user: Some(user),
        sequence: Some(seq.id.clone()),
        t: (lo..hi).map(|t| t as f64 / seq.rate_hz).collect(),
        signals,
        k,
        input_window: model.meta.architecture.input_window(),
        labels: seq.labels[lo..hi]
            .iter()
            .map(|l| l.class().map(|c| c.index()))
            .collect(),
        estimates,
        window_probs: Some(window),
        step_probs: Vec::new(),
    }))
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
