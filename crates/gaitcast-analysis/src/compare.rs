//! Comparing runs: the data of `gaitcast report --compare` (items side by side), of a sweep's
//! page, and `gaitcast diff` (two runs key by key), gathered from the registry alone.
//!
//! # Items
//!
//! A compare item is what a user types, resolved in this order:
//! - `experiment:model`: that model's runs of the experiment (through `experiment_runs`, so a
//!   run it shares with another experiment counts);
//! - an experiment's name: all of its runs;
//! - otherwise a run id, or a prefix of exactly one.
//!
//! An item's runs are grouped by model and, when the experiment's stored spec sweeps that
//! model, by the swept values (read from each run's resolved config, `params` in the catalog):
//! an experiment with two models is two columns, a sweep over four settings of one model four.
//!
//! # Sweeps
//!
//! The swept keys come from the spec text the registry stored for the experiment
//! ([`gaitcast_spec::Spec::variants`]); a key `rf.trees` is the config path `model.trees` of
//! the runs whose `model.name` is `rf`, so a variant's values are recovered from its runs'
//! `params` without the spec file.
//!
//! Every per-user value is the macro AUROC at offset 0 on the users of the run's own dataset
//! (a `test-dataset`'s users are external validation), per user and seed; the renderer averages
//! each user's seeds before any mean or test.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use gaitcast_data::Dataset;
use gaitcast_layout::Checkout;
use gaitcast_registry::{ExperimentName, Registry, Value};
use gaitcast_report::{
    CompareData, CompareItem, CurveKind, CurvePoint, IndexEntry, ParamRow, SweepData, SweepVariant,
    UserScore,
};
use serde::Serialize;
use serde_json::Value as Json;

use crate::error::AnalysisError;

/// The direction of the paired tests (re-exported so that callers need not link the metrics).
pub use gaitcast_eval::Alternative;

/// A metric row of the run's own dataset (rows written before the column existed count too):
/// the filter of `Registry::delta`, on `metrics AS m JOIN runs AS r`.
const OWN: &str = "(m.dataset IS NULL OR r.dataset IS NULL \
     OR m.dataset = regexp_extract(rtrim(r.dataset, '/'), '[^/]+$'))";

/// The runs whose id is in the comma-separated list bound to one parameter (run ids are safe
/// names, without commas).
const IN_RUNS: &str = "list_contains(string_split(?, ','), m.run_id)";

/// One run as the comparison reads it from the catalog.
#[derive(Clone, Debug)]
struct RunRow {
    run_id: String,
    experiment: String,
    model: String,
    arch: String,
    fold: Option<String>,
    user: Option<String>,
    seed: Option<i64>,
    status: String,
    dataset: String,
    fingerprint: String,
    code_version: String,
    /// The resolved config, flattened to dotted paths.
    params: BTreeMap<String, Json>,
}

const RUN_SQL: &str = "SELECT r.run_id, r.experiment, r.model, r.arch, r.fold, r.\"user\", r.seed, \
     r.status, r.dataset, r.dataset_fingerprint, r.code_version, r.params FROM runs r";

fn text(v: Option<&Value>) -> Option<String> {
    v.and_then(Value::as_str).map(str::to_owned)
}

fn run_rows(reg: &Registry, sql: &str, params: &[&str]) -> Result<Vec<RunRow>, AnalysisError> {
    let result = reg.query_with(sql, params)?;
    Ok(result
        .rows
        .iter()
        .filter_map(|r| {
            let params = text(r.get(11))
                .and_then(|t| serde_json::from_str::<Json>(&t).ok())
                .map(|j| flatten(&j))
                .unwrap_or_default();
            Some(RunRow {
                run_id: text(r.first())?,
                experiment: text(r.get(1)).unwrap_or_default(),
                model: text(r.get(2)).unwrap_or_default(),
                arch: text(r.get(3)).unwrap_or_default(),
                fold: text(r.get(4)),
                user: text(r.get(5)),
                seed: r.get(6).and_then(Value::as_i64),
                status: text(r.get(7)).unwrap_or_default(),
                dataset: text(r.get(8)).unwrap_or_default(),
                fingerprint: text(r.get(9)).unwrap_or_default(),
                code_version: text(r.get(10)).unwrap_or_default(),
                params,
            })
        })
        .collect())
}

/// A config flattened to dotted paths: objects are walked, every other value (arrays too) is
/// a leaf, as the catalog's `run_params` table stores it.
pub fn flatten(config: &Json) -> BTreeMap<String, Json> {
    fn walk(prefix: &str, v: &Json, out: &mut BTreeMap<String, Json>) {
        match v {
            Json::Object(map) => {
                for (k, child) in map {
                    let path = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    walk(&path, child, out);
                }
            }
            Json::Null if prefix.is_empty() => {}
            leaf => {
                out.insert(prefix.to_owned(), leaf.clone());
            }
        }
    }
    let mut out = BTreeMap::new();
    walk("", config, &mut out);
    out
}

/// A value as a person reads it: strings without quotes.
fn shown(v: &Json) -> String {
    match v {
        Json::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// The swept keys of an experiment's stored spec, in spec order (`rf.trees`); empty without
/// a sweep or without spec text this code can parse.
fn sweep_keys(spec_yaml: Option<&str>, experiment: &str) -> Vec<String> {
    let Some(yaml) = spec_yaml.filter(|y| !y.trim().is_empty()) else {
        return Vec::new();
    };
    let Ok(spec) = gaitcast_spec::Spec::parse(yaml, &format!("registry:{experiment}.yaml")) else {
        return Vec::new();
    };
    let mut keys: Vec<String> = Vec::new();
    for v in spec.variants() {
        for k in v.sweep.keys() {
            if !keys.contains(k) {
                keys.push(k.clone());
            }
        }
    }
    keys
}

/// The config path of sweep key `model.param…` for runs of that model: `model.param…`.
fn config_path(key: &str) -> Option<(&str, String)> {
    let (model, param) = key.split_once('.')?;
    Some((model, format!("model.{param}")))
}

/// Runs of one model and one setting of its swept keys.
struct Group {
    model: String,
    /// The swept keys of this model (spec spelling) and the group's values.
    values: Vec<(String, Json)>,
    runs: Vec<RunRow>,
}

/// Orders swept values: numbers by value, before any other value, which goes by its text.
fn value_order(a: &Json, b: &Json) -> std::cmp::Ordering {
    match (a.as_f64(), b.as_f64()) {
        (Some(x), Some(y)) => x.total_cmp(&y),
        (Some(_), None) => std::cmp::Ordering::Less,
        (None, Some(_)) => std::cmp::Ordering::Greater,
        (None, None) => shown(a).cmp(&shown(b)),
    }
}

/// The runs grouped by model and swept values: models in order of first appearance, each
/// model's variants in the order of their values (keys in spec order).
fn group_runs(runs: Vec<RunRow>, keys: &[String]) -> Vec<Group> {
    let mut groups: Vec<Group> = Vec::new();
    for run in runs {
        let values: Vec<(String, Json)> = keys
            .iter()
            .filter_map(|k| {
                let (model, path) = config_path(k)?;
                (model == run.model).then(|| {
                    (
                        k.clone(),
                        run.params.get(&path).cloned().unwrap_or(Json::Null),
                    )
                })
            })
            .collect();
        match groups
            .iter_mut()
            .find(|g| g.model == run.model && g.values == values)
        {
            Some(g) => g.runs.push(run),
            None => groups.push(Group {
                model: run.model.clone(),
                values,
                runs: vec![run],
            }),
        }
    }
    let mut models: Vec<String> = Vec::new();
    for g in &groups {
        if !models.contains(&g.model) {
            models.push(g.model.clone());
        }
    }
    groups.sort_by(|a, b| {
        let rank = |g: &Group| models.iter().position(|m| *m == g.model);
        rank(a).cmp(&rank(b)).then_with(|| {
            a.values
                .iter()
                .zip(&b.values)
                .map(|((_, x), (_, y))| value_order(x, y))
                .find(|o| o.is_ne())
                .unwrap_or(std::cmp::Ordering::Equal)
        })
    });
    groups
}

/// `rf[trees=2, window=4]`: the model and its swept values (parameter names without the model).
fn variant_name(model: &str, values: &[(String, Json)]) -> String {
    if values.is_empty() {
        return model.to_owned();
    }
    let parts: Vec<String> = values
        .iter()
        .map(|(k, v)| {
            let param = k.split_once('.').map_or(k.as_str(), |(_, p)| p);
            format!("{param}={}", shown(v))
        })
        .collect();
    format!("{model}[{}]", parts.join(", "))
}

/// One item resolved to its groups of runs, each a column.
struct Resolved {
    reference: String,
    kind: &'static str,
    experiment: String,
    columns: Vec<(String, Group)>,
}

fn experiments(reg: &Registry) -> Result<Vec<String>, AnalysisError> {
    crate::report::experiments(reg)
}

fn experiment_runs(reg: &Registry, experiment: &str) -> Result<Vec<RunRow>, AnalysisError> {
    run_rows(
        reg,
        &format!(
            "{RUN_SQL} JOIN experiment_runs e USING (run_id) WHERE e.experiment = ? ORDER BY r.model, r.fold, r.seed, r.run_id"
        ),
        &[experiment],
    )
}

/// The runs whose id starts with `prefix`.
fn runs_by_prefix(reg: &Registry, prefix: &str) -> Result<Vec<RunRow>, AnalysisError> {
    run_rows(
        reg,
        &format!("{RUN_SQL} WHERE starts_with(r.run_id, ?) ORDER BY r.run_id"),
        &[prefix],
    )
}

/// The one run `reference` names by id or prefix; `what` starts the error messages.
fn one_run(reg: &Registry, what: &str, reference: &str) -> Result<RunRow, AnalysisError> {
    if reference.is_empty() {
        return Err(AnalysisError::Reference(format!("{what}: an empty run id")));
    }
    let mut runs = runs_by_prefix(reg, reference)?;
    match runs.len() {
        1 => Ok(runs.remove(0)),
        0 => Err(AnalysisError::Reference(format!(
            "{what} `{reference}`: no run id starts with it in the registry at {} (`gaitcast query \"SELECT run_id, experiment, model FROM runs\"` lists them)",
            reg.root().display()
        ))),
        n => Err(AnalysisError::Reference(format!(
            "{what} `{reference}`: {n} run ids start with it ({}{}); give more of the id",
            runs.iter()
                .take(4)
                .map(|r| r.run_id.as_str())
                .collect::<Vec<_>>()
                .join(", "),
            if n > 4 { ", …" } else { "" }
        ))),
    }
}

/// An experiment's runs (all, or one model's) as the columns of one item: one column per
/// sweep variant, or one column named after the reference when nothing is swept.
fn columns_of(
    reference: &str,
    experiment: &str,
    plain_kind: &'static str,
    runs: Vec<RunRow>,
    spec_yaml: Option<&str>,
) -> Resolved {
    let keys = sweep_keys(spec_yaml, experiment);
    let groups = group_runs(runs, &keys);
    let single = groups.len() == 1;
    Resolved {
        reference: reference.to_owned(),
        kind: if keys.is_empty() {
            plain_kind
        } else {
            "sweep variant"
        },
        experiment: experiment.to_owned(),
        columns: groups
            .into_iter()
            .map(|g| {
                let label = if single && g.values.is_empty() {
                    reference.to_owned()
                } else {
                    format!("{experiment}:{}", variant_name(&g.model, &g.values))
                };
                (label, g)
            })
            .collect(),
    }
}

fn resolve(reg: &Registry, reference: &str) -> Result<Resolved, AnalysisError> {
    let what = "compare item";
    let known = |reg: &Registry| -> Result<String, AnalysisError> {
        let names = experiments(reg)?;
        Ok(if names.is_empty() {
            "it holds no experiments".to_owned()
        } else {
            format!("its experiments: {}", names.join(", "))
        })
    };
    let spec_of = |name: &str| -> Result<Option<String>, AnalysisError> {
        Ok(reg.experiment(name)?.and_then(|e| e.spec_yaml))
    };
    if let Some((exp, model)) = reference.split_once(':') {
        if ExperimentName::new(exp).is_err() || reg.experiment(exp)?.is_none() {
            return Err(AnalysisError::Reference(format!(
                "{what} `{reference}`: no experiment `{exp}` in the registry at {}; {}",
                reg.root().display(),
                known(reg)?
            )));
        }
        let all = experiment_runs(reg, exp)?;
        let mut models: Vec<String> = all.iter().map(|r| r.model.clone()).collect();
        models.dedup();
        let runs: Vec<RunRow> = all.into_iter().filter(|r| r.model == model).collect();
        if runs.is_empty() {
            return Err(AnalysisError::Reference(format!(
                "{what} `{reference}`: experiment `{exp}` has no runs of a model `{model}` (its models: {})",
                if models.is_empty() {
                    "none, it has no runs yet".to_owned()
                } else {
                    models.join(", ")
                }
            )));
        }
        return Ok(columns_of(
            reference,
            exp,
            "experiment:model",
            runs,
            spec_of(exp)?.as_deref(),
        ));
    }
    if ExperimentName::new(reference).is_ok() && reg.experiment(reference)?.is_some() {
        let runs = experiment_runs(reg, reference)?;
        if runs.is_empty() {
            return Err(AnalysisError::Reference(format!(
                "{what} `{reference}`: experiment `{reference}` has no runs yet (`gaitcast run` it first)"
            )));
        }
        return Ok(columns_of(
            reference,
            reference,
            "experiment",
            runs,
            spec_of(reference)?.as_deref(),
        ));
    }
    let runs = if reference.is_empty() {
        Vec::new()
    } else {
        runs_by_prefix(reg, reference)?
    };
    match runs.len() {
        1 => {
            let run = runs.into_iter().next().ok_or_else(|| {
                AnalysisError::Reference(format!("{what} `{reference}`: the run vanished"))
            })?;
            let label = format!("run {}", &run.run_id[..run.run_id.len().min(12)]);
            Ok(Resolved {
                reference: reference.to_owned(),
                kind: "run",
                experiment: run.experiment.clone(),
                columns: vec![(
                    label,
                    Group {
                        model: run.model.clone(),
                        values: Vec::new(),
                        runs: vec![run],
                    },
                )],
            })
        }
        0 => Err(AnalysisError::Reference(format!(
            "{what} `{reference}`: no experiment, experiment:model or run id (prefix) of that name in the registry at {}; {}",
            reg.root().display(),
            known(reg)?
        ))),
        n => Err(AnalysisError::Reference(format!(
            "{what} `{reference}`: {n} run ids start with it ({}{}); give more of the id",
            runs.iter()
                .take(4)
                .map(|r| r.run_id.as_str())
                .collect::<Vec<_>>()
                .join(", "),
            if n > 4 { ", …" } else { "" }
        ))),
    }
}

/// The run ids of `runs`, comma-separated, for [`IN_RUNS`].
fn id_list(runs: &[RunRow]) -> String {
    runs.iter()
        .map(|r| r.run_id.as_str())
        .collect::<Vec<_>>()
        .join(",")
}

/// Per user and seed of the runs: macro AUROC at offset 0 on their own dataset's users.
fn user_scores(
    reg: &Registry,
    label: &str,
    runs: &[RunRow],
) -> Result<Vec<UserScore>, AnalysisError> {
    let ids = id_list(runs);
    let result = reg.query_with(
        &format!(
            "SELECT m.\"user\", r.seed, avg(m.value) FROM metrics m JOIN runs r USING (run_id) \
             WHERE {IN_RUNS} AND m.metric = 'auroc' AND m.class = 'macro' AND m.\"offset\" = 0 \
             AND r.status = 'done' AND m.value IS NOT NULL AND {OWN} \
             GROUP BY m.\"user\", r.seed ORDER BY m.\"user\", r.seed"
        ),
        &[&ids],
    )?;
    Ok(result
        .rows
        .iter()
        .filter_map(|r| {
            Some(UserScore {
                model: label.to_owned(),
                user: text(r.first())?,
                seed: r.get(1).and_then(Value::as_i64).map(|s| s as u64),
                auroc: r.get(2)?.as_f64()?,
            })
        })
        .collect())
}

/// The mean over users (each user's seeds averaged first) of the macro AUROC per offset, with
/// its 95 % interval over users.
fn curve(reg: &Registry, label: &str, runs: &[RunRow]) -> Result<Vec<CurvePoint>, AnalysisError> {
    let ids = id_list(runs);
    let result = reg.query_with(
        &format!(
            "SELECT m.\"offset\", m.\"user\", avg(m.value) FROM metrics m JOIN runs r USING (run_id) \
             WHERE {IN_RUNS} AND m.metric = 'auroc' AND m.class = 'macro' AND r.status = 'done' \
             AND m.value IS NOT NULL AND {OWN} GROUP BY m.\"offset\", m.\"user\" \
             ORDER BY m.\"offset\", m.\"user\""
        ),
        &[&ids],
    )?;
    let mut by_offset: BTreeMap<i64, Vec<f64>> = BTreeMap::new();
    for r in &result.rows {
        if let (Some(o), Some(v)) = (
            r.first().and_then(Value::as_i64),
            r.get(2).and_then(Value::as_f64),
        ) {
            by_offset.entry(o).or_default().push(v);
        }
    }
    Ok(by_offset
        .into_iter()
        .filter_map(|(offset, values)| {
            let ci = gaitcast_eval::logit_mean_ci(&values, 0.95).ok();
            Some(CurvePoint {
                model: label.to_owned(),
                offset: i32::try_from(offset).ok()?,
                auroc: values.iter().sum::<f64>() / values.len() as f64,
                kind: CurveKind::Model,
                ci_low: ci.as_ref().map(|c| c.lower),
                ci_high: ci.as_ref().map(|c| c.upper),
            })
        })
        .collect())
}

/// The distinct values of `f` over the runs, joined with `, `.
fn joined(runs: &[RunRow], f: impl Fn(&RunRow) -> &str) -> String {
    let mut seen: Vec<&str> = Vec::new();
    for r in runs {
        let v = f(r);
        if !v.is_empty() && !seen.contains(&v) {
            seen.push(v);
        }
    }
    seen.join(", ")
}

/// Datasets opened once per path (for the rate and the synthetic flag).
#[derive(Default)]
struct Datasets(BTreeMap<String, Option<(f64, bool)>>);

impl Datasets {
    fn facts(&mut self, root: &Path, path: &str) -> Option<(f64, bool)> {
        *self.0.entry(path.to_owned()).or_insert_with(|| {
            Dataset::open(root.join(path))
                .ok()
                .map(|d| (d.manifest.rate_hz, d.manifest.source.synthetic))
        })
    }
}

/// The configuration keys whose value differs between the columns: per column a key's one
/// value, or how many it takes among the column's runs (folds, seeds).
fn param_rows(columns: &[&[RunRow]]) -> Vec<ParamRow> {
    let mut keys: BTreeSet<&str> = BTreeSet::new();
    for runs in columns {
        for r in *runs {
            keys.extend(r.params.keys().map(String::as_str));
        }
    }
    let mut rows = Vec::new();
    for key in keys {
        let values: Vec<Option<String>> = columns
            .iter()
            .map(|runs| {
                let mut seen: Vec<String> = Vec::new();
                for r in *runs {
                    if let Some(v) = r.params.get(key) {
                        let v = shown(v);
                        if !seen.contains(&v) {
                            seen.push(v);
                        }
                    }
                }
                match seen.len() {
                    0 => None,
                    1 => seen.pop(),
                    n => {
                        seen.sort();
                        let some: Vec<&str> = seen.iter().take(4).map(String::as_str).collect();
                        Some(format!(
                            "{n} values: {}{}",
                            some.join(", "),
                            if n > 4 { ", …" } else { "" }
                        ))
                    }
                }
            })
            .collect();
        if values.windows(2).any(|w| w[0] != w[1]) {
            rows.push(ParamRow {
                key: key.to_owned(),
                values,
            });
        }
    }
    rows
}

/// A folder name for a comparison of `references`: `compare-<a>-vs-<b>…`, with every character
/// outside `[A-Za-z0-9._-]` written `-`, at most 100 characters.
pub fn compare_slug(references: &[String]) -> String {
    let joined = references.join("-vs-");
    let clean: String = joined
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-') {
                c
            } else {
                '-'
            }
        })
        .take(100)
        .collect();
    Checkout::compare_folder(clean.trim_start_matches('.'))
}

/// Everything the comparison page of `references` shows (see the [module docs](self)), with
/// the direction `alternative` about `earlier − later` for every pair.
///
/// Fails naming an item that resolves to nothing (an unknown name, an experiment without runs,
/// a model the experiment lacks, a run prefix that matches none or several runs), and when
/// fewer than two columns result.
pub fn gather_compare(
    root: &Path,
    reg: &Registry,
    references: &[String],
    alternative: Alternative,
) -> Result<CompareData, AnalysisError> {
    let mut resolved = Vec::new();
    for (i, r) in references.iter().enumerate() {
        if references[..i].contains(r) {
            return Err(AnalysisError::Reference(format!(
                "compare item `{r}` is given twice"
            )));
        }
        resolved.push(resolve(reg, r)?);
    }
    let mut data = CompareData {
        title: references.join(" vs "),
        alternative,
        generated_at: Some(gaitcast_registry::now_rfc3339()),
        ..Default::default()
    };
    let mut datasets = Datasets::default();
    let mut columns: Vec<Vec<RunRow>> = Vec::new();
    for item in resolved {
        for (label, group) in item.columns {
            if data.items.iter().any(|i| i.label == label) {
                return Err(AnalysisError::Reference(format!(
                    "compare items `{}`: the runs of {label} are named twice",
                    item.reference
                )));
            }
            let runs = group.runs;
            data.user_auroc.extend(user_scores(reg, &label, &runs)?);
            data.offset_curves.extend(curve(reg, &label, &runs)?);
            let dataset = joined(&runs, |r| &r.dataset);
            let facts = runs.first().and_then(|r| datasets.facts(root, &r.dataset));
            if data.rate_hz <= 0.0 {
                data.rate_hz = facts.map_or(0.0, |f| f.0);
            }
            data.items.push(CompareItem {
                label,
                reference: item.reference.clone(),
                kind: item.kind.to_owned(),
                experiment: item.experiment.clone(),
                model: group.model.clone(),
                n_runs: runs.len(),
                n_failed: runs.iter().filter(|r| r.status != "done").count(),
                dataset,
                dataset_fingerprint: joined(&runs, |r| &r.fingerprint),
                code_version: joined(&runs, |r| &r.code_version),
                synthetic: facts.is_some_and(|f| f.1),
            });
            columns.push(runs);
        }
    }
    if data.items.len() < 2 {
        return Err(AnalysisError::Reference(format!(
            "compare {}: that is {} column; give two items or more (experiments, experiment:model or run ids)",
            references.join(" "),
            data.items.len()
        )));
    }
    if data.rate_hz <= 0.0 {
        // Without a readable dataset, the paper's rate; offsets stay in samples either way.
        data.rate_hz = 30.0;
    }
    let refs: Vec<&[RunRow]> = columns.iter().map(Vec::as_slice).collect();
    data.params = param_rows(&refs);
    Ok(data)
}

/// The sweep page's data of `experiment`, or `None` when its stored spec sweeps nothing.
pub fn gather_sweep(
    root: &Path,
    reg: &Registry,
    experiment: &str,
) -> Result<Option<SweepData>, AnalysisError> {
    let exp = reg.experiment(experiment)?.ok_or_else(|| {
        AnalysisError::Reference(format!(
            "experiment {experiment} is not in the registry ({})",
            reg.root().display()
        ))
    })?;
    let keys = sweep_keys(exp.spec_yaml.as_deref(), experiment);
    if keys.is_empty() {
        return Ok(None);
    }
    let runs = experiment_runs(reg, experiment)?;
    let first = runs.first().cloned();
    let mut data = SweepData {
        experiment: experiment.to_owned(),
        keys: keys.clone(),
        generated_at: Some(gaitcast_registry::now_rfc3339()),
        ..Default::default()
    };
    if let Some(r) = &first {
        data.dataset = r.dataset.clone();
        data.dataset_fingerprint = joined(&runs, |r| &r.fingerprint);
        data.code_version = joined(&runs, |r| &r.code_version);
        data.synthetic = Datasets::default()
            .facts(root, &r.dataset)
            .is_some_and(|f| f.1);
    }
    for g in group_runs(runs, &keys) {
        let label = variant_name(&g.model, &g.values);
        data.user_auroc.extend(user_scores(reg, &label, &g.runs)?);
        data.variants.push(SweepVariant {
            model: g.model.clone(),
            label,
            values: g.values,
            n_runs: g.runs.len(),
            n_failed: g.runs.iter().filter(|r| r.status != "done").count(),
        });
    }
    Ok(Some(data))
}

/// The index page's entry of a sweep page: `<experiment> · sweep`, linking
/// `<experiment>/sweep.html`, with the best variant (mean over users of each user's seed mean).
pub fn sweep_index_entry(data: &SweepData) -> IndexEntry {
    let mut per_user: BTreeMap<(&str, &str), (f64, usize)> = BTreeMap::new();
    for s in data.user_auroc.iter().filter(|s| s.auroc.is_finite()) {
        let e = per_user
            .entry((s.model.as_str(), s.user.as_str()))
            .or_default();
        e.0 += s.auroc;
        e.1 += 1;
    }
    let mut means: BTreeMap<&str, (f64, usize)> = BTreeMap::new();
    for ((label, _), (sum, n)) in &per_user {
        let e = means.entry(label).or_default();
        e.0 += sum / *n as f64;
        e.1 += 1;
    }
    let best = means
        .iter()
        .map(|(label, (s, n))| (*label, s / *n as f64))
        .fold(None, |acc: Option<(&str, f64)>, x| match acc {
            Some(a) if a.1 >= x.1 => Some(a),
            _ => Some(x),
        });
    let mut models: Vec<String> = data.variants.iter().map(|v| v.model.clone()).collect();
    models.dedup();
    IndexEntry {
        name: format!("{} \u{b7} sweep", data.experiment),
        href: format!("{}/sweep.html", data.experiment),
        description: Some(format!(
            "{} variants over {}",
            data.variants.len(),
            data.keys.join(", ")
        )),
        dataset: data.dataset.clone(),
        code_version: data.code_version.clone(),
        synthetic: data.synthetic,
        models,
        n_runs: data.variants.iter().map(|v| v.n_runs).sum(),
        n_failed: data.variants.iter().map(|v| v.n_failed).sum(),
        headline: best.map(|(label, v)| format!("best {label} {v:.3} (mean AUROC at k)")),
        generated_at: None,
    }
}

/// Index entries for the comparison pages already written under `reports` (the folders
/// `compare-*/` with an `index.html`), in name order, so that `report --all` keeps linking them.
pub fn compare_index_entries(reports: &std::path::Path) -> Vec<IndexEntry> {
    let Ok(dir) = std::fs::read_dir(reports) else {
        return Vec::new();
    };
    let mut names: Vec<String> = dir
        .flatten()
        .filter_map(|e| e.file_name().to_str().map(str::to_owned))
        .filter(|n| Checkout::parse_compare_folder(n).is_some() && gaitcast_layout::is_safe_name(n))
        .filter(|n| reports.join(n).join(gaitcast_report::INDEX_HTML).is_file())
        .collect();
    names.sort();
    names
        .into_iter()
        .map(|n| IndexEntry {
            href: format!("{n}/{}", gaitcast_report::INDEX_HTML),
            headline: Some("comparison page (gaitcast report --compare)".to_owned()),
            name: n,
            ..Default::default()
        })
        .collect()
}

/// One side of a [`RunDiff`].
#[derive(Clone, Debug, Serialize)]
pub struct RunSide {
    pub run_id: String,
    pub experiment: String,
    pub model: String,
    pub arch: String,
    pub fold: Option<String>,
    pub user: Option<String>,
    pub seed: Option<i64>,
    pub status: String,
    pub dataset: String,
    pub dataset_fingerprint: String,
    pub code_version: String,
}

/// A config key whose value differs (`None`: that run's config lacks it).
#[derive(Clone, Debug, Serialize)]
pub struct KeyDiff {
    pub key: String,
    pub a: Option<Json>,
    pub b: Option<Json>,
}

/// A metric of both runs: the mean over the run's test users of its own dataset, class macro.
#[derive(Clone, Debug, Serialize)]
pub struct MetricDiff {
    pub metric: String,
    pub offset: i64,
    pub a: Option<f64>,
    pub b: Option<f64>,
    /// `b − a`, when both have it.
    pub diff: Option<f64>,
}

/// AUROC over the target-window offsets both runs scored.
#[derive(Clone, Debug, Serialize)]
pub struct OffsetSummary {
    pub n_offsets: usize,
    pub mean_a: f64,
    pub mean_b: f64,
    /// Mean over the offsets of `b − a`.
    pub mean_diff: f64,
    /// The largest `|b − a|` and the offset where it is (the first such).
    pub max_abs_diff: f64,
    pub at_offset: i64,
    /// Each run's offset with the highest AUROC, and that AUROC.
    pub best_a: (i64, f64),
    pub best_b: (i64, f64),
}

/// Two runs key by key: `gaitcast diff`.
#[derive(Clone, Debug, Serialize)]
pub struct RunDiff {
    pub a: RunSide,
    pub b: RunSide,
    /// The resolved config's flattened paths whose values differ, in path order.
    pub config: Vec<KeyDiff>,
    pub same_dataset: bool,
    pub same_code: bool,
    /// The metrics at offset 0 (AUROC at the current time first).
    pub metrics: Vec<MetricDiff>,
    /// AUROC per target-window offset (both runs' offsets), and its summary.
    pub auroc_by_offset: Vec<MetricDiff>,
    pub offsets: Option<OffsetSummary>,
}

fn side(r: &RunRow) -> RunSide {
    RunSide {
        run_id: r.run_id.clone(),
        experiment: r.experiment.clone(),
        model: r.model.clone(),
        arch: r.arch.clone(),
        fold: r.fold.clone(),
        user: r.user.clone(),
        seed: r.seed,
        status: r.status.clone(),
        dataset: r.dataset.clone(),
        dataset_fingerprint: r.fingerprint.clone(),
        code_version: r.code_version.clone(),
    }
}

/// (metric, offset) → mean over the run's own users, class macro.
fn run_metrics(
    reg: &Registry,
    run_id: &str,
) -> Result<BTreeMap<(String, i64), f64>, AnalysisError> {
    let result = reg.query_with(
        &format!(
            "SELECT m.metric, m.\"offset\", avg(m.value) FROM metrics m JOIN runs r USING (run_id) \
             WHERE m.run_id = ? AND m.class = 'macro' AND m.value IS NOT NULL AND {OWN} \
             GROUP BY m.metric, m.\"offset\" ORDER BY m.metric, m.\"offset\""
        ),
        &[run_id],
    )?;
    Ok(result
        .rows
        .iter()
        .filter_map(|r| Some(((text(r.first())?, r.get(1)?.as_i64()?), r.get(2)?.as_f64()?)))
        .collect())
}

/// Compares two runs named by id or prefix: config keys that differ, dataset and fingerprint,
/// code version, and the metrics (see [`RunDiff`]).
pub fn diff_runs(reg: &Registry, a: &str, b: &str) -> Result<RunDiff, AnalysisError> {
    let ra = one_run(reg, "diff: run", a)?;
    let rb = one_run(reg, "diff: run", b)?;
    let keys: BTreeSet<&String> = ra.params.keys().chain(rb.params.keys()).collect();
    let config = keys
        .into_iter()
        .filter(|k| ra.params.get(*k) != rb.params.get(*k))
        .map(|k| KeyDiff {
            key: k.clone(),
            a: ra.params.get(k).cloned(),
            b: rb.params.get(k).cloned(),
        })
        .collect();
    let ma = run_metrics(reg, &ra.run_id)?;
    let mb = run_metrics(reg, &rb.run_id)?;
    let both: BTreeSet<&(String, i64)> = ma.keys().chain(mb.keys()).collect();
    let row = |(metric, offset): &(String, i64)| {
        let (x, y) = (
            ma.get(&(metric.clone(), *offset)).copied(),
            mb.get(&(metric.clone(), *offset)).copied(),
        );
        MetricDiff {
            metric: metric.clone(),
            offset: *offset,
            a: x,
            b: y,
            diff: x.zip(y).map(|(x, y)| y - x),
        }
    };
    let mut metrics: Vec<MetricDiff> = both.iter().filter(|k| k.1 == 0).map(|k| row(k)).collect();
    // AUROC at the current time first: the headline.
    metrics.sort_by_key(|m| (m.metric != "auroc", m.metric.clone()));
    let auroc_by_offset: Vec<MetricDiff> = both
        .iter()
        .filter(|k| k.0 == "auroc")
        .map(|k| row(k))
        .collect();
    let paired: Vec<(i64, f64, f64)> = auroc_by_offset
        .iter()
        .filter_map(|m| Some((m.offset, m.a?, m.b?)))
        .collect();
    let offsets = (paired.len() > 1).then(|| {
        let n = paired.len() as f64;
        let best = |f: fn(&(i64, f64, f64)) -> f64| {
            paired
                .iter()
                .map(|p| (p.0, f(p)))
                .fold(
                    (0, f64::NEG_INFINITY),
                    |acc, x| if x.1 > acc.1 { x } else { acc },
                )
        };
        let (at_offset, max_abs_diff) = paired
            .iter()
            .map(|p| (p.0, (p.2 - p.1).abs()))
            .fold((0, -1.0), |acc, x| if x.1 > acc.1 { x } else { acc });
        OffsetSummary {
            n_offsets: paired.len(),
            mean_a: paired.iter().map(|p| p.1).sum::<f64>() / n,
            mean_b: paired.iter().map(|p| p.2).sum::<f64>() / n,
            mean_diff: paired.iter().map(|p| p.2 - p.1).sum::<f64>() / n,
            max_abs_diff,
            at_offset,
            best_a: best(|p| p.1),
            best_b: best(|p| p.2),
        }
    });
    Ok(RunDiff {
        same_dataset: ra.dataset == rb.dataset && ra.fingerprint == rb.fingerprint,
        same_code: ra.code_version == rb.code_version,
        a: side(&ra),
        b: side(&rb),
        config,
        metrics,
        auroc_by_offset,
        offsets,
    })
}

fn opt_json(v: &Option<Json>) -> String {
    v.as_ref().map_or_else(|| "(absent)".to_owned(), shown)
}

fn num(v: Option<f64>) -> String {
    v.map_or_else(|| "—".to_owned(), |v| format!("{v:.3}"))
}

fn signed(v: Option<f64>) -> String {
    v.map_or_else(|| "—".to_owned(), |v| format!("{v:+.3}"))
}

impl RunDiff {
    /// The diff as pretty JSON (the struct's fields; non-finite numbers as `null`).
    pub fn to_json(&self) -> String {
        // A struct of strings, numbers and JSON values always serialises.
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// The diff as text for a terminal: the two runs, dataset and code, the config keys that
    /// differ, the metrics at offset 0 and the AUROC over offsets.
    pub fn to_text(&self) -> String {
        let mut out = String::new();
        let line = |out: &mut String, s: String| {
            out.push_str(&s);
            out.push('\n');
        };
        for (name, s) in [("A", &self.a), ("B", &self.b)] {
            line(
                &mut out,
                format!(
                    "{name}  {}  experiment {}, model {} ({}), fold {}, seed {}, {}",
                    s.run_id,
                    s.experiment,
                    s.model,
                    s.arch,
                    s.fold.as_deref().unwrap_or("—"),
                    s.seed.map_or_else(|| "—".to_owned(), |x| x.to_string()),
                    s.status
                ),
            );
        }
        if self.same_dataset {
            line(
                &mut out,
                format!(
                    "dataset       same: {} (fingerprint {})",
                    self.a.dataset, self.a.dataset_fingerprint
                ),
            );
        } else {
            line(
                &mut out,
                format!(
                    "dataset       A: {} (fingerprint {})\n              B: {} (fingerprint {})",
                    self.a.dataset,
                    self.a.dataset_fingerprint,
                    self.b.dataset,
                    self.b.dataset_fingerprint
                ),
            );
        }
        if self.same_code {
            line(
                &mut out,
                format!("code version  same: {}", self.a.code_version),
            );
        } else {
            line(
                &mut out,
                format!(
                    "code version  A: {}\n              B: {}",
                    self.a.code_version, self.b.code_version
                ),
            );
        }
        if self.config.is_empty() {
            line(&mut out, "config        identical".to_owned());
        } else {
            line(
                &mut out,
                format!("config        {} key(s) differ (A → B):", self.config.len()),
            );
            let width = self.config.iter().map(|k| k.key.len()).max().unwrap_or(0);
            for k in &self.config {
                line(
                    &mut out,
                    format!(
                        "  {:width$}  {} → {}",
                        k.key,
                        opt_json(&k.a),
                        opt_json(&k.b)
                    ),
                );
            }
        }
        if self.metrics.is_empty() {
            line(&mut out, "metrics       none recorded".to_owned());
        } else {
            line(
                &mut out,
                "metrics at offset 0 (macro, mean over each run's test users):".to_owned(),
            );
            let width = self
                .metrics
                .iter()
                .map(|m| m.metric.len())
                .max()
                .unwrap_or(0);
            line(
                &mut out,
                format!("  {:width$}  {:>7}  {:>7}  {:>7}", "", "A", "B", "B − A"),
            );
            for m in &self.metrics {
                line(
                    &mut out,
                    format!(
                        "  {:width$}  {:>7}  {:>7}  {:>7}",
                        m.metric,
                        num(m.a),
                        num(m.b),
                        signed(m.diff)
                    ),
                );
            }
        }
        if let Some(o) = &self.offsets {
            line(
                &mut out,
                format!(
                    "AUROC over {} offsets: mean A {:.3}, B {:.3}, B − A {:+.3}; largest |B − A| {:.3} at offset {}; best offset A {} ({:.3}), B {} ({:.3})",
                    o.n_offsets,
                    o.mean_a,
                    o.mean_b,
                    o.mean_diff,
                    o.max_abs_diff,
                    o.at_offset,
                    o.best_a.0,
                    o.best_a.1,
                    o.best_b.0,
                    o.best_b.1
                ),
            );
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn run(id: &str, model: &str, params: Json) -> RunRow {
        RunRow {
            run_id: id.into(),
            experiment: "e".into(),
            model: model.into(),
            arch: String::new(),
            fold: None,
            user: None,
            seed: Some(0),
            status: "done".into(),
            dataset: "data/x".into(),
            fingerprint: "f".into(),
            code_version: "c".into(),
            params: flatten(&params),
        }
    }

    #[test]
    fn configs_flatten_to_dotted_leaves() {
        let flat =
            flatten(&json!({"model": {"lr": 0.1, "channels": [8, 8], "name": "tcn"}, "seed": 3}));
        let keys: Vec<&str> = flat.keys().map(String::as_str).collect();
        assert_eq!(keys, ["model.channels", "model.lr", "model.name", "seed"]);
        assert_eq!(flat["model.channels"], json!([8, 8]));
    }

    #[test]
    fn runs_group_by_model_and_swept_values() {
        let keys = vec!["rf.trees".to_owned(), "tcn.lr".to_owned()];
        let runs = vec![
            run(
                "a",
                "rf",
                json!({"model": {"trees": 2, "name": "rf"}, "seed": 0}),
            ),
            run(
                "b",
                "rf",
                json!({"model": {"trees": 4, "name": "rf"}, "seed": 0}),
            ),
            run(
                "c",
                "rf",
                json!({"model": {"trees": 2, "name": "rf"}, "seed": 1}),
            ),
            run("d", "tcn", json!({"model": {"lr": 0.01, "name": "tcn"}})),
        ];
        let groups = group_runs(runs, &keys);
        let got: Vec<(String, usize)> = groups
            .iter()
            .map(|g| (variant_name(&g.model, &g.values), g.runs.len()))
            .collect();
        assert_eq!(
            got,
            [
                ("rf[trees=2]".to_owned(), 2),
                ("rf[trees=4]".to_owned(), 1),
                ("tcn[lr=0.01]".to_owned(), 1)
            ]
        );
    }

    #[test]
    fn parameter_rows_keep_only_keys_that_differ_between_columns() {
        let a = [
            run("a1", "tcn", json!({"model": {"lr": 0.1}, "seed": 0})),
            run("a2", "tcn", json!({"model": {"lr": 0.1}, "seed": 1})),
        ];
        let b = [
            run("b1", "tcn", json!({"model": {"lr": 0.2}, "seed": 0})),
            run(
                "b2",
                "tcn",
                json!({"model": {"lr": 0.2}, "seed": 1, "extra": true}),
            ),
        ];
        let rows = param_rows(&[&a, &b]);
        let got: Vec<(&str, Vec<Option<String>>)> = rows
            .iter()
            .map(|r| (r.key.as_str(), r.values.clone()))
            .collect();
        assert_eq!(
            got,
            [
                ("extra", vec![None, Some("true".to_owned())]),
                (
                    "model.lr",
                    vec![Some("0.1".to_owned()), Some("0.2".to_owned())]
                ),
            ]
        );
    }

    #[test]
    fn slugs_are_safe_folder_names() {
        let refs = [
            "tiny".to_owned(),
            "sweep:rf".to_owned(),
            "../x y".to_owned(),
        ];
        assert_eq!(compare_slug(&refs), "compare-tiny-vs-sweep-rf-vs-..-x-y");
        assert!(!compare_slug(&refs).contains('/'));
    }
}
