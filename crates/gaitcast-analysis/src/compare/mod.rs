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

mod diff;
mod sweep;
pub use diff::{KeyDiff, MetricDiff, OffsetSummary, RunDiff, RunSide, diff_runs};
pub use sweep::{gather_sweep, sweep_index_entry};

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

#[cfg(test)]
mod tests;
