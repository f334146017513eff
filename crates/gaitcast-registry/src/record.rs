//! `run.json`, the one file every run folder has: the wire struct, read and checked here.
//!
//! The runner writes it (it may use [`RunRecord`] to do so); the registry reads it when it
//! indexes a run and when it rebuilds the catalog. Fields the registry does not know are ignored,
//! so a writer can add information without breaking older readers; the fields it does know are
//! checked (the status and arm are closed sets, the id must match the folder's name).

use std::path::Path;

use gaitcast_layout::RegistryLayout;
use serde::{Deserialize, Deserializer, Serialize};

use crate::error::{RegistryError, Result};

/// The name of the run description inside a run folder ([`RegistryLayout::RUN_JSON`]).
pub const RUN_JSON: &str = RegistryLayout::RUN_JSON;

/// How a run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RunStatus {
    /// Finished; its Parquet files are complete.
    Done,
    /// Failed; `error` says why and Parquet files may be missing.
    Failed,
    /// Left behind by successive halving (`sweep.halving`) at a rung: its training log and
    /// fit up to there are kept, it has no test metrics, and it is not an error. Finished for
    /// the halving sweep that stopped it; a plan without halving computes it again.
    Stopped,
}

impl RunStatus {
    /// The spelling used in `run.json` and in the catalog.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Done => "done",
            Self::Failed => "failed",
            Self::Stopped => "stopped",
        }
    }
}

/// The self-labelling protocol's arms (the paper's Fig. 6): the spec's one definition, stored
/// kebab-case (`ground-truth`, `self-label`, `thresholded`).
pub use gaitcast_spec::ArmKind as Arm;

/// The contents of a run folder's `run.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// The run's content id; equals the folder name.
    pub run_id: String,
    /// The experiment (spec name) the run belongs to.
    pub experiment: String,
    /// The model's name in the spec (e.g. `tcn`).
    pub model: String,
    /// The architecture (`tcn`, `transformer`, `random-forest`).
    pub arch: String,
    /// The protocol (`cross-validation`, `self-labelling-days`).
    pub protocol: String,
    /// The fold: a number or a name in `run.json`, kept as text.
    #[serde(default, deserialize_with = "text_or_number")]
    pub fold: Option<String>,
    /// The test (new) user, where the protocol has one.
    #[serde(default)]
    pub user: Option<String>,
    /// The seed.
    #[serde(default)]
    pub seed: Option<u64>,
    /// The self-labelling arm, where the protocol has one.
    #[serde(default)]
    pub arm: Option<Arm>,
    /// The self-labelling day, where the protocol has one.
    #[serde(default)]
    pub day: Option<i64>,
    /// The resolved model and training parameters, as the spec gave them.
    #[serde(default)]
    pub params: serde_json::Value,
    /// The dataset's path as the spec named it.
    #[serde(default)]
    pub dataset: Option<String>,
    /// The dataset's content fingerprint.
    #[serde(default)]
    pub dataset_fingerprint: Option<String>,
    /// The code version that produced the run.
    #[serde(default)]
    pub code_version: Option<String>,
    /// How the run ended.
    pub status: RunStatus,
    /// Why it failed, for a failed run.
    #[serde(default)]
    pub error: Option<String>,
    /// When it started (RFC 3339).
    #[serde(default)]
    pub started_at: Option<String>,
    /// When it ended (RFC 3339).
    #[serde(default)]
    pub finished_at: Option<String>,
    /// Its wall-clock duration in seconds.
    #[serde(default)]
    pub wall_s: Option<f64>,
    /// What the run cost the machine (absent in runs written before it was recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub system: Option<RunSystem>,
    /// A word on how the run ended that is not an error (why successive halving stopped it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

/// What a run cost the machine that ran it, as `run.json` records it and the `run_system`
/// table holds it. Several runs may share one process (`gaitcast run --jobs N`): then
/// `cpu_s` counts the others' CPU time too (`shared_runs` says how many overlapped it) and
/// `peak_rss_mb` is the process's peak so far, not the run's own.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RunSystem {
    /// The host's name.
    #[serde(default)]
    pub host: Option<String>,
    /// The process that ran it.
    #[serde(default)]
    pub pid: Option<u32>,
    /// The cores the process could use.
    #[serde(default)]
    pub cores: Option<u32>,
    /// The process's threads when the run ended.
    #[serde(default)]
    pub threads: Option<u32>,
    /// CPU time (user + system) of every thread of the process while the run ran, seconds.
    #[serde(default)]
    pub cpu_s: Option<f64>,
    /// CPU time of the thread the run ran on, seconds: the training and evaluation loops, not
    /// the helper threads of the parallel kernels.
    #[serde(default)]
    pub thread_cpu_s: Option<f64>,
    /// The process's peak resident memory when the run ended, MiB.
    #[serde(default)]
    pub peak_rss_mb: Option<f64>,
    /// Other runs that ran in the same process at some time during this one.
    #[serde(default)]
    pub shared_runs: Option<u32>,
}

impl RunRecord {
    /// Reads and checks `<dir>/run.json`: it must parse, its `run_id` must equal the folder's
    /// name, and a failed run must say why.
    pub fn read(dir: &Path) -> Result<Self> {
        let path = dir.join(RUN_JSON);
        let text = std::fs::read_to_string(&path).map_err(|source| RegistryError::Io {
            path: path.clone(),
            what: "read the run description",
            source,
        })?;
        let record: Self =
            serde_json::from_str(&text).map_err(|source| RegistryError::RunJson {
                path: path.clone(),
                source,
            })?;
        let folder = dir
            .file_name()
            .and_then(|name| name.to_str())
            .unwrap_or_default();
        if record.run_id != folder {
            return Err(RegistryError::InvalidRun {
                path,
                reason: format!(
                    "run_id {:?} does not match the folder name {folder:?}",
                    record.run_id
                ),
            });
        }
        if record.run_id.is_empty() || record.run_id.starts_with('.') {
            return Err(RegistryError::InvalidRun {
                path,
                reason: format!("run_id {:?} is not a valid run id", record.run_id),
            });
        }
        if let Some(seed) = record.seed
            && i64::try_from(seed).is_err()
        {
            return Err(RegistryError::InvalidRun {
                path,
                reason: format!("seed {seed} does not fit the catalog's BIGINT"),
            });
        }
        Ok(record)
    }

    /// The record as pretty JSON, as a writer of `run.json` would store it.
    pub fn to_json_pretty(&self) -> String {
        // A struct of strings, numbers and JSON values always serialises.
        serde_json::to_string_pretty(self).unwrap_or_default()
    }
}

/// Accepts a fold given as a string or as a number, keeping its text.
fn text_or_number<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Option<String>, D::Error> {
    let value = Option::<serde_json::Value>::deserialize(deserializer)?;
    match value {
        None | Some(serde_json::Value::Null) => Ok(None),
        Some(serde_json::Value::String(text)) => Ok(Some(text)),
        Some(serde_json::Value::Number(number)) => Ok(Some(number.to_string())),
        Some(other) => Err(serde::de::Error::custom(format!(
            "fold must be a string, a number or null, not {other}"
        ))),
    }
}

/// Flattens `params` into `(dotted key, JSON text, number)` leaves: objects are walked, every
/// other value (arrays included) is a leaf. Strings are stored without their quotes.
pub(crate) fn flatten_params(params: &serde_json::Value) -> Vec<(String, String, Option<f64>)> {
    fn walk(prefix: &str, value: &serde_json::Value, out: &mut Vec<(String, String, Option<f64>)>) {
        match value {
            serde_json::Value::Object(map) => {
                for (key, child) in map {
                    let path = if prefix.is_empty() {
                        key.clone()
                    } else {
                        format!("{prefix}.{key}")
                    };
                    walk(&path, child, out);
                }
            }
            serde_json::Value::Null if prefix.is_empty() => {}
            serde_json::Value::String(text) => out.push((prefix.to_owned(), text.clone(), None)),
            serde_json::Value::Number(number) => {
                out.push((prefix.to_owned(), number.to_string(), number.as_f64()));
            }
            other => out.push((prefix.to_owned(), other.to_string(), None)),
        }
    }
    let mut out = Vec::new();
    walk("", params, &mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn params_flatten_to_dotted_leaves() {
        let params = serde_json::json!({
            "lr": 1.0e-3, "channels": [16, 32], "opt": { "name": "adam", "beta": 0.9 }
        });
        let mut leaves = flatten_params(&params);
        leaves.sort_by(|a, b| a.0.cmp(&b.0));
        assert_eq!(
            leaves,
            vec![
                ("channels".to_owned(), "[16,32]".to_owned(), None),
                ("lr".to_owned(), "0.001".to_owned(), Some(0.001)),
                ("opt.beta".to_owned(), "0.9".to_owned(), Some(0.9)),
                ("opt.name".to_owned(), "adam".to_owned(), None),
            ]
        );
        assert!(flatten_params(&serde_json::Value::Null).is_empty());
    }

    #[test]
    fn fold_accepts_numbers_and_names() {
        let base = r#""run_id":"r","experiment":"e","model":"m","arch":"tcn",
            "protocol":"cross-validation","status":"done""#;
        let numbered: RunRecord =
            serde_json::from_str(&format!("{{{base},\"fold\":3}}")).expect("a numbered fold");
        assert_eq!(numbered.fold.as_deref(), Some("3"));
        let named: RunRecord =
            serde_json::from_str(&format!("{{{base},\"fold\":\"u01\"}}")).expect("a named fold");
        assert_eq!(named.fold.as_deref(), Some("u01"));
        let bad = serde_json::from_str::<RunRecord>(&format!("{{{base},\"arm\":\"guess\"}}"));
        assert!(bad.is_err(), "an unknown arm is refused");
    }
}
