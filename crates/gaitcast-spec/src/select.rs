//! Recipe selection inside the training users (`select:`).
//!
//! ```yaml
//! select:
//!   inner-folds: 3        # grouped k-fold over each outer fold's training users
//!   seed: 0               # shuffles the training users into the inner folds
//!   candidates:
//!     tcn: [ {}, { epochs: 10, min-epochs: 4 } ]
//!     rf:  [ {}, { trees: 200, min-samples-leaf: 2 } ]
//! ```
//!
//! Each candidate is a set of keys laid over the model as written in `models:` (`{}` is the
//! model itself) and checked like a model entry; the architecture cannot change. For every outer
//! fold, each candidate is trained on the inner folds' training users and scored (macro AUROC at
//! k, each inner test user's value, mean over all of them) on their test users; the best mean
//! wins (the first listed on a tie) and is trained on all the outer fold's training users. The
//! outer test user never enters: it is in no inner fold. The candidates, the inner folds and the
//! seed are part of the run's identity; each fold's choice is recorded (`selection.parquet`).

use serde_json::{Value as Json, json};
use serde_yaml::Value as Yaml;

use crate::error::Problems;
use crate::model::ModelSpec;
use crate::path::FieldPath;

/// The most candidates one model may list.
pub const MAX_CANDIDATES: usize = 8;

/// What a run with selection carries: the scheme and its candidates (checked model specs).
#[derive(Debug, Clone, PartialEq)]
pub struct Selection {
    pub inner_folds: usize,
    pub seed: u64,
    pub candidates: Vec<ModelSpec>,
}

impl Selection {
    /// The form hashed into the run's identity.
    pub fn to_json(&self) -> Json {
        json!({
            "inner-folds": self.inner_folds,
            "seed": self.seed,
            "candidates": self.candidates.iter().map(ModelSpec::to_json).collect::<Vec<_>>(),
            "by": "macro AUROC at offset 0, mean over the inner test users",
        })
    }
}

/// The raw `select:` block.
#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub(crate) struct RawSelect {
    #[serde(default = "three")]
    pub inner_folds: i64,
    #[serde(default)]
    pub seed: u64,
    pub candidates: serde_yaml::Mapping,
}

fn three() -> i64 {
    3
}

/// Checks `select:` against the models as written (`raw_models`, the `models:` mapping, and
/// `models`, their checked specs); the selections per model name.
pub(crate) fn check(
    raw: Option<&RawSelect>,
    raw_models: &serde_yaml::Mapping,
    models: &[crate::spec::Model],
    p: &mut Problems,
) -> Vec<(String, Selection)> {
    let Some(raw) = raw else {
        return Vec::new();
    };
    let at = FieldPath::root().key("select");
    let inner_folds =
        crate::check::at_least(p, &at.key("inner-folds"), "inner-folds", raw.inner_folds, 2);
    let mut out = Vec::new();
    if raw.candidates.is_empty() {
        p.push(
            at.key("candidates"),
            "select.candidates must name at least one model",
        );
    }
    for (key, value) in &raw.candidates {
        let Yaml::String(name) = key else {
            p.push(
                at.key("candidates"),
                "candidate lists are keyed by model name",
            );
            continue;
        };
        let here = at.key("candidates").key(name);
        let Some(model) = models.iter().find(|m| &m.name == name) else {
            p.push(
                here,
                format!("select names {name:?}, which is not a model of this spec"),
            );
            continue;
        };
        let Some(base) = raw_models.get(key).and_then(Yaml::as_mapping) else {
            continue;
        };
        let Yaml::Sequence(list) = value else {
            p.push(
                here,
                "a model's candidates are a list of settings ({} is the model itself)",
            );
            continue;
        };
        if list.is_empty() || list.len() > MAX_CANDIDATES {
            p.push(
                here.clone(),
                format!("list 1 to {MAX_CANDIDATES} candidates, got {}", list.len()),
            );
            continue;
        }
        let mut candidates = Vec::new();
        for (i, c) in list.iter().enumerate() {
            let at_c = here.index(i);
            let overrides = match c {
                Yaml::Mapping(m) => m.clone(),
                Yaml::Null => serde_yaml::Mapping::new(),
                _ => {
                    p.push(at_c, "a candidate is a mapping of model settings");
                    continue;
                }
            };
            if overrides.contains_key(Yaml::String("arch".into())) {
                p.push(
                    at_c.key("arch"),
                    "a candidate keeps its model's architecture",
                );
                continue;
            }
            let mut merged = base.clone();
            for (k, v) in overrides {
                merged.insert(k, v);
            }
            match ModelSpec::parse(&Yaml::Mapping(merged)) {
                Ok(spec) if spec.arch() == model.spec.arch() => {
                    if candidates.contains(&spec) {
                        p.push(at_c, "this candidate is the same recipe as an earlier one");
                    } else {
                        candidates.push(spec);
                    }
                }
                Ok(_) => p.push(at_c, "a candidate keeps its model's architecture"),
                Err(problems) => {
                    for (rel, msg) in problems.into_vec() {
                        p.push(at_c.join(&rel), msg);
                    }
                }
            }
        }
        out.push((
            name.clone(),
            Selection {
                inner_folds,
                seed: raw.seed,
                candidates,
            },
        ));
    }
    out
}
