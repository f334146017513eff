//! What an experiment's pending runs will cost, from what this registry has measured, before
//! any of them runs (`gaitcast check`).
//!
//! # What is counted
//!
//! Per model of the spec: the pending runs, and the trainings they still need — one per
//! cross-validation run; for the self-labelling days each distinct training once
//! ([`crate::day0::day_trainings`]' keys, as the runs will share them), leaving out those already
//! committed in `registry/shared/` and the day-0 trainings a finished cross-validation run
//! stands in for ([`crate::day0::cross_validation_inputs`]).
//!
//! # What a training costs
//!
//! From the finished runs of the registry on the same dataset (its fingerprint) and the same
//! architecture; when some of them used exactly the same model recipe (the resolved `model`
//! config without its name) only those. A training's seconds are the sum of its epochs'
//! `seconds` in the run's `train_log.parquet` (a self-labelling day `d` is the epochs
//! `d·1000 + e`; a reused shared training's log carries the seconds of the run that trained it);
//! a run's overhead (reading, scoring, writing) is its `run.json` wall time less its trainings'
//! seconds, from the runs of the same protocol, at least 0. The estimate is
//!
//! ```text
//! trainings × median training seconds + pending runs × median overhead
//! ```
//!
//! summed over the models: run time, as measured (under whatever `--jobs` and load the finished
//! runs had). A model with no finished run to learn from has no estimate, and says so.
//!
//! When only another recipe of the architecture has run, its trainings stand in per epoch: a
//! training's seconds over its epochs, times the epochs the spec allows (`epochs`). Another
//! recipe's epoch count says nothing of this one's (a 6-epoch check would otherwise stand in
//! for a 30-epoch training at a fifth of its cost), and early stopping may end sooner: that
//! estimate is an upper bound, and `check` says so.

use crate::day0::Day0Store;
use crate::error::RunnerError;
use crate::results::TrainLogRow;
use crate::runner::{Planned, Workspace};
use gaitcast_registry::{RunRecord, rows};
use gaitcast_spec::model::{Arch, TransformerDesign};
use gaitcast_spec::{RunPlan, RunProtocol};
use serde_json::Value as Json;
use std::collections::{BTreeMap, BTreeSet};

/// At most this many finished runs' training logs are read per model (the newest first): a
/// median needs no more, and `check` stays fast on a registry of thousands of runs.
pub const MAX_RUNS_READ: usize = 64;

/// What the registry measured for one model of the spec.
#[derive(Debug, Clone, PartialEq)]
pub struct Measured {
    /// Finished runs whose logs were read.
    pub runs: usize,
    /// Trainings found in their logs.
    pub trainings: usize,
    /// Median seconds of one training.
    pub training_s: f64,
    /// Median seconds of a run besides its trainings (0 without a run of the same protocol).
    pub overhead_s: f64,
    /// Whether the runs used exactly the spec's model recipe (else only its architecture).
    pub same_recipe: bool,
    /// For another recipe: the median seconds of one of its epochs and the epochs the spec
    /// allows, whose product is `training_s` (an upper bound: early stopping may end sooner).
    pub per_epoch: Option<(f64, u32)>,
}

/// One model's pending work and its expected cost.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelEstimate {
    /// The model's name in the spec.
    pub model: String,
    /// Its architecture (`tcn`, `transformer`, `random-forest`).
    pub arch: String,
    /// Its design where the architecture has several (the Transformer's `per-window` or
    /// `banded`), else empty: only finished runs of the same architecture and design stand in
    /// for it.
    pub design: String,
    /// Runs not done yet.
    pub pending_runs: usize,
    /// Trainings those runs plan (one per cross-validation run, one per self-labelling day).
    pub planned_trainings: usize,
    /// The distinct trainings among them not committed in the shared store yet: what runs.
    pub trainings: usize,
    /// What the registry measured, or `None` when it has no finished run to learn from.
    pub measured: Option<Measured>,
}

impl ModelEstimate {
    /// Expected seconds of run time, when measured.
    pub fn seconds(&self) -> Option<f64> {
        self.measured
            .as_ref()
            .map(|m| self.trainings as f64 * m.training_s + self.pending_runs as f64 * m.overhead_s)
    }
}

/// The expected cost of an experiment's pending runs.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    pub models: Vec<ModelEstimate>,
}

impl Estimate {
    /// Seconds of run time of the measured models, and whether every model with pending runs
    /// was measured.
    pub fn total_s(&self) -> (f64, bool) {
        let total = self.models.iter().filter_map(ModelEstimate::seconds).sum();
        let complete = self
            .models
            .iter()
            .all(|m| m.pending_runs == 0 || m.measured.is_some());
        (total, complete)
    }
}

fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    })
}

/// The resolved model config without its name: what makes two runs the same recipe.
fn recipe(config: &Json) -> Json {
    let mut model = config.get("model").cloned().unwrap_or(Json::Null);
    if let Json::Object(fields) = &mut model {
        fields.remove("name");
    }
    model
}

/// A model's design where its architecture has several (the Transformer's `per-window`, the
/// default a config leaves out, or `banded`): designs differ in cost by orders of magnitude,
/// so another recipe only stands in for one of the same design.
fn design(config: &Json) -> &str {
    let model = config.get("model");
    let transformer = Arch::Transformer.name();
    match model.and_then(|m| m.get("design")).and_then(Json::as_str) {
        Some(design) => design,
        None if model.and_then(|m| m.get("arch")).and_then(Json::as_str) == Some(transformer) => {
            TransformerDesign::default().name()
        }
        None => "",
    }
}

fn protocol_name(plan: &RunPlan) -> &'static str {
    match plan.protocol {
        RunProtocol::CrossValidation => "cross-validation",
        RunProtocol::SelfLabellingDays { .. } => "self-labelling-days",
    }
}

/// Seconds and epochs of each training in a run's log: one per day (`epoch / 1000`).
fn trainings_of(log: &[TrainLogRow]) -> Vec<(f64, u32)> {
    let mut per_day: BTreeMap<i32, (f64, u32)> = BTreeMap::new();
    for r in log {
        let day = per_day.entry(r.epoch / 1000).or_default();
        day.0 += r.seconds;
        // Day ≥ 1's row `d·1000` is its start (0 s), not an epoch.
        if r.epoch % 1000 != 0 {
            day.1 += 1;
        }
    }
    per_day.into_values().collect()
}

/// The epochs a resolved config allows its training (`model.epochs`).
fn epochs_of(config: &Json) -> Option<u32> {
    config
        .get("model")
        .and_then(|m| m.get("epochs"))
        .and_then(Json::as_u64)
        .and_then(|e| u32::try_from(e).ok())
}

/// The expected cost of `planned`'s pending runs from the finished runs of `ws`'s registry.
pub fn estimate(ws: &Workspace, planned: &Planned) -> Result<Estimate, RunnerError> {
    let layout = ws.layout();
    let fingerprint = &planned.dataset.manifest.fingerprint;
    let dataset = planned.dataset.manifest.name.as_str();
    let store = Day0Store::new(layout.clone(), fingerprint, &ws.code_version);
    // Day-0 trainings that finished cross-validation runs stand in for cost nothing.
    let from_runs = if planned
        .runs
        .iter()
        .any(|r| matches!(r.protocol, RunProtocol::SelfLabellingDays { .. }))
    {
        store.cross_validation_keys(dataset)
    } else {
        BTreeMap::new()
    };
    // The registry's finished runs on this dataset, newest first.
    let mut finished: Vec<RunRecord> = planned
        .done
        .iter()
        .filter_map(|id| RunRecord::read(&layout.run(id)).ok())
        .filter(|r| r.dataset_fingerprint.as_deref() == Some(fingerprint.as_str()))
        .collect();
    finished.sort_by(|a, b| b.finished_at.cmp(&a.finished_at));
    let mut models = Vec::new();
    // The spec's models in plan order, each once.
    let mut seen = BTreeSet::new();
    let names: Vec<&str> = planned
        .runs
        .iter()
        .map(|r| r.model.as_str())
        .filter(|n| seen.insert(*n))
        .collect();
    for name in names {
        let runs: Vec<&RunPlan> = planned.runs.iter().filter(|r| r.model == name).collect();
        let Some(first) = runs.first() else { continue };
        let arch = first.spec.arch().name().to_string();
        let pending: Vec<&RunPlan> = runs
            .iter()
            .copied()
            .filter(|r| !planned.done.contains(r.id.as_str()))
            .collect();
        let (mut planned_trainings, mut keys, mut cv) = (0, BTreeSet::new(), 0);
        for plan in &pending {
            match store.trainings(plan, dataset) {
                Some(days) => {
                    planned_trainings += days.len();
                    keys.extend(
                        days.into_iter()
                            .filter(|t| {
                                let from_run = t.day == 0 && from_runs.contains_key(&t.key);
                                !store.has(t) && !from_run
                            })
                            .map(|t| (t.day, t.key)),
                    );
                }
                None => {
                    // With `select:`, every candidate also trains once per inner fold (on
                    // fewer users: counted as whole trainings, so the estimate errs high).
                    let n = 1 + plan
                        .select
                        .as_ref()
                        .map_or(0, |s| s.candidates.len() * s.inner_folds);
                    planned_trainings += n;
                    cv += n;
                }
            }
        }
        let want = recipe(&first.config);
        let want_design = design(&first.config);
        let of_arch: Vec<&RunRecord> = finished
            .iter()
            .filter(|r| r.arch == arch && design(&r.params) == want_design)
            .collect();
        let same: Vec<&RunRecord> = of_arch
            .iter()
            .copied()
            .filter(|r| recipe(&r.params) == want)
            .collect();
        let same_recipe = !same.is_empty();
        let sample = if same_recipe { same } else { of_arch };
        let protocol = protocol_name(first);
        // Another recipe stands in per epoch, scaled to the epochs this one allows.
        let scale_to = if same_recipe {
            None
        } else {
            epochs_of(&first.config)
        };
        let (mut trainings, mut epochs, mut overheads, mut read) =
            (Vec::new(), Vec::new(), Vec::new(), 0);
        for r in sample.into_iter().take(MAX_RUNS_READ) {
            let path = layout.run(&r.run_id).join("train_log.parquet");
            let Ok(log) = rows::read_file::<TrainLogRow>(&path) else {
                continue;
            };
            let log: Vec<TrainLogRow> = log.into_iter().map(|(_, row)| row).collect();
            let days = trainings_of(&log);
            if days.is_empty() {
                continue;
            }
            read += 1;
            if r.protocol == protocol
                && let Some(wall) = r.wall_s
            {
                overheads.push((wall - days.iter().map(|d| d.0).sum::<f64>()).max(0.0));
            }
            for (seconds, n) in days {
                trainings.push(seconds);
                if n > 0 {
                    epochs.push(seconds / f64::from(n));
                }
            }
        }
        let n_trainings = trainings.len();
        let per_epoch = scale_to.and_then(|e| median(&mut epochs).map(|s| (s, e)));
        let training = match per_epoch {
            Some((epoch_s, e)) => Some(epoch_s * f64::from(e)),
            None => median(&mut trainings),
        };
        let measured = training.map(|training_s| Measured {
            runs: read,
            trainings: n_trainings,
            training_s,
            overhead_s: median(&mut overheads).unwrap_or(0.0),
            same_recipe,
            per_epoch,
        });
        models.push(ModelEstimate {
            model: name.to_string(),
            arch,
            design: want_design.to_string(),
            pending_runs: pending.len(),
            planned_trainings,
            trainings: keys.len() + cv,
            measured,
        });
    }
    Ok(Estimate { models })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_transformer_of_another_design_is_not_a_stand_in() {
        let config = |model: Json| serde_json::json!({ "model": model, "format": 1 });
        let per_window = config(serde_json::json!({ "arch": "transformer", "epochs": 30 }));
        let banded = config(serde_json::json!({ "arch": "transformer", "design": "banded" }));
        let tcn = config(serde_json::json!({ "arch": "tcn" }));
        assert_eq!(design(&per_window), "per-window");
        assert_eq!(design(&banded), "banded");
        assert_ne!(design(&per_window), design(&banded));
        assert_eq!(
            design(&tcn),
            design(&config(serde_json::json!({ "arch": "tcn", "lr": 0.1 })))
        );
    }

    #[test]
    fn median_of_odd_and_even_counts() {
        assert_eq!(median(&mut []), None);
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&mut [4.0, 1.0, 2.0, 3.0]), Some(2.5));
    }

    #[test]
    fn a_log_of_three_days_is_three_trainings() {
        let row = |epoch: i32, seconds: f64| TrainLogRow {
            epoch,
            train_loss: 0.0,
            val_loss: None,
            val_auroc: None,
            seconds,
        };
        let log = [
            row(1, 1.0),
            row(2, 2.0),
            row(1000, 0.0),
            row(1001, 4.0),
            row(2001, 5.0),
        ];
        assert_eq!(trainings_of(&log), vec![(3.0, 2), (4.0, 1), (5.0, 1)]);
        let config = serde_json::json!({ "model": { "arch": "tcn", "epochs": 30 } });
        assert_eq!(epochs_of(&config), Some(30));
        assert_eq!(epochs_of(&serde_json::json!({ "model": {} })), None);
    }
}
