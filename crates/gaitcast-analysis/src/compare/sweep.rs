//! A sweep's page: every variant of a swept experiment, and its index entry.

use super::*;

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
