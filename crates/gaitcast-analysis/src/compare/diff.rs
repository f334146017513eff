//! Two runs key by key: the config paths that differ, dataset and fingerprint, code version,
//! fold, seed, metrics at k and over the offsets (`gaitcast diff`).

use super::*;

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
    /// Wall time, seconds.
    pub wall_s: Option<f64>,
    /// What it cost the machine (`run_system`); `None` for runs written before it was kept.
    pub system: Option<gaitcast_registry::RunSystem>,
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
        wall_s: None,
        system: None,
    }
}

/// A side with its wall time and system figures from the run's record.
fn side_of(reg: &Registry, r: &RunRow) -> Result<RunSide, AnalysisError> {
    let mut out = side(r);
    if let Some(entry) = reg.run(r.run_id.as_str())? {
        out.wall_s = entry.record.wall_s;
        out.system = entry.record.system;
    }
    Ok(out)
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
        a: side_of(reg, &ra)?,
        b: side_of(reg, &rb)?,
        config,
        metrics,
        auroc_by_offset,
        offsets,
    })
}

/// `system        A: 12.3 s wall, 20.1 s CPU (…), 410 MiB peak, 9 threads on host (shared with 1 run)`.
fn system_lines(a: &RunSide, b: &RunSide) -> String {
    let one = |s: &RunSide| {
        let wall = s
            .wall_s
            .map_or("—".to_owned(), |w| format!("{w:.1} s wall"));
        let Some(y) = &s.system else {
            return format!("{wall}; no system figures (written before they were kept)");
        };
        let secs = |v: Option<f64>| v.map_or("—".to_owned(), |v| format!("{v:.1} s"));
        format!(
            "{wall}, CPU {} (its thread {}), peak memory {}, {} threads, {} cores, host {}{}",
            secs(y.cpu_s),
            secs(y.thread_cpu_s),
            y.peak_rss_mb
                .map_or("—".to_owned(), |m| format!("{m:.0} MiB")),
            y.threads.map_or("—".to_owned(), |t| t.to_string()),
            y.cores.map_or("—".to_owned(), |c| c.to_string()),
            y.host.as_deref().unwrap_or("—"),
            match y.shared_runs {
                Some(0) | None => String::new(),
                Some(n) => format!(
                    " (process shared with {n} other run(s): CPU and memory are the process's)"
                ),
            }
        )
    };
    format!("system        A: {}\n              B: {}", one(a), one(b))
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
        line(&mut out, system_lines(&self.a, &self.b));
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
