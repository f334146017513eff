//! The suit pipeline replayed offline: each model runs, sample by sample as on the suit, over
//! the recorded sequences of the users its run held out; every classified step and every
//! ground-truth mode switch is written as Parquet under `registry/suit-evals/<eval-id>/`,
//! which the registry's `suit_steps` and `suit_switches` views read.
//!
//! The folder is written as `.tmp-<eval-id>-<pid>` and renamed into place when complete, so a
//! half-written evaluation is never visible; evaluating the same models on the same data with
//! the same pipeline settings again replaces it (same id). The paths are
//! [`RegistryLayout`]'s, the rows and columns [`gaitcast_registry::rows`]'s.

use std::path::{Path, PathBuf};
use std::time::Instant;

use gaitcast_data::Dataset;
use gaitcast_models::TrainedModel;
use gaitcast_registry::rows::{self, Row, SuitKey, SuitStepRow, SuitSwitchRow};
use gaitcast_registry::{ModelEntry, Registry};
use gaitcast_suit::{EvalSummary, PipelineConfig, SequenceEval, UserSummary};
use serde::Serialize;
use sha2::{Digest, Sha256};

use crate::error::RunnerError;
use crate::results::rows_error;
use crate::runner::{Workspace, layout_error};
use gaitcast_layout::{RegistryLayout, fs};

/// Where suit evaluations live under the registry root ([`RegistryLayout::SUIT_EVALS_DIR`]).
pub const SUIT_EVALS_DIR: &str = RegistryLayout::SUIT_EVALS_DIR;

/// One model's part of an evaluation.
#[derive(Debug, Clone)]
pub struct ModelEval {
    pub model: ModelEntry,
    /// The users replayed (the run's held-out users).
    pub users: Vec<UserSummary>,
    pub summary: EvalSummary,
    /// Samples pushed through the pipeline, and the seconds it took.
    pub samples: usize,
    pub seconds: f64,
}

/// A finished evaluation.
#[derive(Debug, Clone)]
pub struct SuitEval {
    pub eval_id: String,
    pub dir: PathBuf,
    pub models: Vec<ModelEval>,
    /// Every step and switch of every model pooled.
    pub summary: EvalSummary,
}

#[derive(Serialize)]
struct EvalJson<'a> {
    eval_id: &'a str,
    dataset: String,
    dataset_fingerprint: &'a str,
    models: Vec<&'a str>,
    pipeline: &'a PipelineConfig,
    created_at: String,
}

/// Evaluates `models` on `dataset` (relative to the workspace root, or absolute) and records
/// the result in the registry. `progress` hears one line per model.
pub fn evaluate(
    ws: &Workspace,
    models: &[ModelEntry],
    dataset: &Path,
    config: &PipelineConfig,
    mut progress: impl FnMut(&str),
) -> Result<SuitEval, RunnerError> {
    config.check()?;
    if models.is_empty() {
        return Err(RunnerError::Plan("no model to evaluate".into()));
    }
    let data = Dataset::open(ws.root.join(dataset))?;
    let eval_id = eval_id(models, &data.manifest.fingerprint, config);
    let mut reg = Registry::open(&ws.registry)?;
    let mut results = Vec::new();
    let mut all: Vec<(usize, SequenceEval)> = Vec::new();
    for (index, entry) in models.iter().enumerate() {
        let run = reg.run(&entry.run_id)?.ok_or_else(|| {
            RunnerError::Plan(format!("run {} is not in the registry", entry.run_id))
        })?;
        let user = run.record.user.clone().ok_or_else(|| {
            RunnerError::Plan(format!(
                "run {} holds out no single user; the suit replays a held-out user's sequences",
                entry.run_id
            ))
        })?;
        let model = TrainedModel::load(&entry.dir)?;
        let started = Instant::now();
        let mut evals = Vec::new();
        let mut samples = 0;
        for seq_entry in data.manifest.sequences.iter().filter(|s| s.user == user) {
            let seq = data.load(seq_entry)?;
            samples += seq.len();
            evals.push(gaitcast_suit::evaluate_sequence(&model, &seq, config)?);
        }
        if evals.is_empty() {
            return Err(RunnerError::Plan(format!(
                "dataset {} has no sequence of user {user} (held out by run {})",
                dataset.display(),
                entry.run_id
            )));
        }
        let summary = gaitcast_suit::pool(&evals);
        let seconds = started.elapsed().as_secs_f64();
        progress(&format!(
            "[{}/{}] {} ({} {}, user {user}): {} steps, accuracy {}, median switch latency {}, {:.1} s",
            index + 1,
            models.len(),
            entry.model_id,
            entry.experiment,
            entry.model,
            summary.n_steps,
            summary.accuracy.map_or("-".into(), |a| format!("{a:.3}")),
            summary
                .latency_median_s
                .map_or("-".into(), |l| format!("{l:+.2} s")),
            seconds
        ));
        results.push(ModelEval {
            model: entry.clone(),
            users: gaitcast_suit::per_user(&evals),
            summary,
            samples,
            seconds,
        });
        all.extend(evals.into_iter().map(|e| (index, e)));
    }

    let layout = ws.layout();
    fs::create_dir_all(&layout.suit_evals()).map_err(layout_error)?;
    let tmp = layout.suit_eval_staging(&eval_id, std::process::id());
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).map_err(|e| RunnerError::io(&tmp, e))?;
    write_kind(
        &tmp,
        &eval_id,
        models,
        &all,
        |e| &e.steps,
        |m, s| SuitStepRow {
            key: key(m, &s.sequence, &s.user),
            leg: s.leg.to_owned(),
            t1: s.t1 as i64,
            t2: s.t2 as i64,
            t3: s.t3 as i64,
            detected_at: s.detected_at as i64,
            detected_s: s.detected_s,
            class: s.class.to_owned(),
            truth: s.truth.map(str::to_owned),
            correct: s.correct,
            p_sa: s.p_sa,
            p_lg: s.p_lg,
            p_sd: s.p_sd,
            kind: s.kind.map(str::to_owned),
            transition: s.transition.map(str::to_owned),
        },
    )?;
    write_kind(
        &tmp,
        &eval_id,
        models,
        &all,
        |e| &e.switches,
        |m, s| SuitSwitchRow {
            key: key(m, &s.sequence, &s.user),
            sample: s.sample as i64,
            time_s: s.time_s,
            from: s.from.to_owned(),
            to: s.to.to_owned(),
            detected: s.detected,
            step_leg: s.step_leg.map(str::to_owned),
            latency_s: s.latency_s,
            detection_latency_s: s.detection_latency_s,
            first_step_t2: s.first_step_t2.map(|t| t as i64),
            lag_steps: s.lag_steps,
            lag_s: s.lag_s,
        },
    )?;
    let meta = EvalJson {
        eval_id: &eval_id,
        dataset: dataset.display().to_string(),
        dataset_fingerprint: &data.manifest.fingerprint,
        models: models.iter().map(|m| m.model_id.as_str()).collect(),
        pipeline: config,
        created_at: gaitcast_registry::now_rfc3339(),
    };
    let json = serde_json::to_vec_pretty(&meta).map_err(|e| RunnerError::Write {
        path: tmp.join(RegistryLayout::EVAL_JSON),
        message: e.to_string(),
    })?;
    std::fs::write(tmp.join(RegistryLayout::EVAL_JSON), json)
        .map_err(|e| RunnerError::io(&tmp, e))?;
    let dir = layout.suit_eval(&eval_id);
    let _ = std::fs::remove_dir_all(&dir);
    fs::commit_dir(&tmp, &dir).map_err(layout_error)?;
    reg.refresh_views()?;
    let pooled: Vec<SequenceEval> = all.into_iter().map(|(_, e)| e).collect();
    Ok(SuitEval {
        eval_id,
        dir,
        models: results,
        summary: gaitcast_suit::pool(&pooled),
    })
}

fn eval_id(models: &[ModelEntry], fingerprint: &str, config: &PipelineConfig) -> String {
    let mut h = Sha256::new();
    for m in models {
        h.update(m.model_id.as_bytes());
        h.update([0]);
    }
    h.update(fingerprint.as_bytes());
    h.update(serde_json::to_vec(config).unwrap_or_default());
    hex::encode(&h.finalize()[..8])
}

/// Which model replayed which sequence: the columns both files open with after `eval_id`.
fn key(model: &ModelEntry, sequence: &str, user: &str) -> SuitKey {
    SuitKey {
        model_id: model.model_id.to_string(),
        experiment: model.experiment.to_string(),
        model: model.model.clone(),
        sequence: sequence.to_owned(),
        user: user.to_owned(),
    }
}

/// Writes one file of a suit kind into `dir`: a row per record (`records` picks a sequence's
/// steps or switches), each with the model that produced it.
fn write_kind<T, R: Row>(
    dir: &Path,
    eval_id: &str,
    models: &[ModelEntry],
    all: &[(usize, SequenceEval)],
    records: impl Fn(&SequenceEval) -> &[T],
    row: impl Fn(&ModelEntry, &T) -> R,
) -> Result<(), RunnerError> {
    let rows: Vec<R> = all
        .iter()
        .flat_map(|(i, e)| records(e).iter().map(|s| row(&models[*i], s)))
        .collect();
    let path = dir.join(R::KIND.file_name());
    rows::write_file(&path, &[eval_id], &rows).map_err(rows_error)
}
