//! Naming models and choosing δ: the one place that turns a user's model reference into a model
//! of the catalog, and an experiment into its δ.
//!
//! # Model references
//!
//! [`ModelRef`] parses what a user types:
//!
//! - `best`: the best TCN in the registry;
//! - `experiment:model`: that model of that experiment (through `experiment_runs`, so a run the
//!   experiment shares with another one counts);
//! - anything else: a model id, or a prefix of exactly one.
//!
//! "Best" ranks models by their mean macro AUROC at offset 0 over every metric row of their run
//! (held-out users, and a second dataset's users when there is one), ties broken by id.
//!
//! # δ
//!
//! [`Registry::delta`] is the one definition of δ, used by the planner (self-labelling's
//! `delta: { from-experiment }`), `publish`/`rollback` and the report alike: over the
//! experiment's runs as `experiment_runs` lists them (view `experiment_metrics`, done runs
//! only), on the users of the experiment's own dataset (a `test-dataset`'s users are external
//! validation, not what δ is chosen on; the own dataset is the folder the run's spec names,
//! which is the dataset's name), the macro AUROC of one model is averaged per target offset
//! over each user's seeds first and then over users (the user is the independent unit), and
//! `gaitcast_eval::select_delta` picks the offset. An experiment without such rows gives no δ:
//! that is [`RegistryError::NoDelta`], naming the experiment, never a default offset.

use std::fmt;
use std::str::FromStr;

use duckdb::ToSql;

use crate::error::{RegistryError, Result};
use crate::ids::{ExperimentName, IdArg, ModelId};
use crate::open::Registry;
use crate::query::{MODEL_COLUMNS, ModelEntry, text};

/// A model as a user names it; parse one with [`str::parse`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ModelRef {
    /// A model id, or a prefix of one.
    IdPrefix(String),
    /// A model of an experiment, by its name in the spec.
    Of {
        /// The experiment.
        experiment: ExperimentName,
        /// The model's name in the experiment's spec.
        model: String,
    },
    /// The best TCN in the registry.
    Best,
    /// The model an alias names now (`@production`).
    Alias(String),
}

impl FromStr for ModelRef {
    type Err = RegistryError;

    /// `best`, `@alias`, `experiment:model`, or an id (prefix); names are checked as path
    /// segments.
    fn from_str(text: &str) -> Result<Self> {
        if text == "best" {
            return Ok(Self::Best);
        }
        if let Some(alias) = text.strip_prefix('@') {
            if !gaitcast_layout::is_safe_name(alias) {
                return Err(RegistryError::InvalidId {
                    what: "alias",
                    value: alias.to_owned(),
                    reason: "use ASCII letters, digits, '-', '_' or '.' (@production)",
                });
            }
            return Ok(Self::Alias(alias.to_owned()));
        }
        if let Some((experiment, model)) = text.split_once(':') {
            let experiment = ExperimentName::new(experiment)?;
            if !gaitcast_layout::is_safe_name(model) {
                return Err(RegistryError::InvalidId {
                    what: "model name",
                    value: model.to_owned(),
                    reason: "use ASCII letters, digits, '-', '_' or '.' (experiment:model)",
                });
            }
            return Ok(Self::Of {
                experiment,
                model: model.to_owned(),
            });
        }
        // A prefix obeys an id's rules.
        ModelId::new(text)?;
        Ok(Self::IdPrefix(text.to_owned()))
    }
}

impl fmt::Display for ModelRef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::IdPrefix(prefix) => f.write_str(prefix),
            Self::Of { experiment, model } => write!(f, "{experiment}:{model}"),
            Self::Best => f.write_str("best"),
            Self::Alias(alias) => write!(f, "@{alias}"),
        }
    }
}

/// How a reference was resolved.
#[derive(Clone, Debug, PartialEq)]
pub enum Resolution {
    /// The reference was the model's id, or a prefix of it alone.
    ById,
    /// The best fold of `experiment:model`, with its mean macro AUROC at offset 0.
    BestOf {
        /// The reference's experiment.
        experiment: ExperimentName,
        /// The reference's model name.
        model: String,
        /// The model's mean macro AUROC at offset 0.
        auroc: f64,
    },
    /// The best TCN in the registry, with its mean macro AUROC at offset 0.
    BestTcn {
        /// The model's mean macro AUROC at offset 0.
        auroc: f64,
    },
    /// The model an alias names, with the change that set it.
    ByAlias {
        alias: String,
        /// When it was set, and why.
        set_at: String,
        note: Option<String>,
    },
}

impl fmt::Display for Resolution {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::ById => f.write_str("by id"),
            Self::BestOf {
                experiment,
                model,
                auroc,
            } => write!(
                f,
                "best fold of {experiment}:{model} (AUROC {auroc:.3} at offset 0)"
            ),
            Self::BestTcn { auroc } => {
                write!(f, "best TCN in the registry (AUROC {auroc:.3} at offset 0)")
            }
            Self::ByAlias {
                alias,
                set_at,
                note,
            } => {
                write!(f, "alias @{alias}, set {set_at}")?;
                match note {
                    Some(note) => write!(f, " ({note})"),
                    None => Ok(()),
                }
            }
        }
    }
}

/// A model resolved from a reference.
#[derive(Clone, Debug, PartialEq)]
pub struct Resolved {
    /// The model.
    pub entry: ModelEntry,
    /// How it was found.
    pub how: Resolution,
}

impl Resolved {
    /// The experiment whose δ goes with this model: the one the reference named, else the one
    /// that computed the model's run.
    pub fn experiment(&self) -> &ExperimentName {
        match &self.how {
            Resolution::BestOf { experiment, .. } => experiment,
            Resolution::ById | Resolution::BestTcn { .. } | Resolution::ByAlias { .. } => {
                &self.entry.experiment
            }
        }
    }
}

/// δ of one model of an experiment.
#[derive(Clone, Debug, PartialEq)]
pub struct Delta {
    /// The experiment.
    pub experiment: ExperimentName,
    /// The model whose curve it was chosen on.
    pub model: String,
    /// δ: the target offset, in samples, with the best mean macro AUROC.
    pub offset: i64,
    /// That mean macro AUROC.
    pub auroc: f64,
    /// How many done runs of the model the curve is over: a reader compares it with the runs
    /// the experiment plans for that model (the runner does, before δ enters a plan).
    pub runs: usize,
}

/// The ranking of models by mean macro AUROC at offset 0; `{filter}` narrows `models AS m`.
const RANKED: &str = "SELECT m.model_id, avg(x.value) AS auroc FROM models AS m \
     JOIN run_metrics AS x ON x.run_id = m.run_id \
     WHERE x.metric = 'auroc' AND x.class = 'macro' AND x.\"offset\" = 0 {filter} \
     GROUP BY m.model_id ORDER BY auroc DESC NULLS LAST, m.model_id LIMIT 1";

/// `models AS m` narrowed to one model name of one experiment, through `experiment_runs`.
const OF_EXPERIMENT: &str = "AND m.model = ? AND m.run_id IN \
     (SELECT run_id FROM experiment_runs WHERE experiment = ?)";

impl Registry {
    /// The one model `reference` names (see the [module docs](self)).
    ///
    /// Fails with [`RegistryError::NoModel`] when nothing matches (for `best` and
    /// `experiment:model`: nothing with metrics at offset 0) and with
    /// [`RegistryError::AmbiguousModel`] when an id prefix matches several models.
    pub fn resolve_model(&self, reference: &ModelRef) -> Result<Resolved> {
        let (model_id, how) = match reference {
            ModelRef::Best => {
                let (id, auroc) = self.best("AND m.arch = 'tcn'", &[])?.ok_or_else(|| {
                    no_model(reference, "no TCN model with metrics in the registry")
                })?;
                (id, Resolution::BestTcn { auroc })
            }
            ModelRef::Of { experiment, model } => {
                let (id, auroc) =
                    self.best(OF_EXPERIMENT, &[model, experiment])?
                        .ok_or_else(|| {
                            no_model(
                                reference,
                                &format!(
                                    "no model {model:?} with metrics in experiment {experiment:?}"
                                ),
                            )
                        })?;
                let how = Resolution::BestOf {
                    experiment: experiment.clone(),
                    model: model.clone(),
                    auroc,
                };
                (id, how)
            }
            ModelRef::IdPrefix(prefix) => {
                (self.one_by_prefix(reference, prefix)?, Resolution::ById)
            }
            ModelRef::Alias(alias) => {
                let change = self.alias_target(alias)?.ok_or_else(|| {
                    let known = self
                        .aliases()
                        .map(|a| {
                            a.iter()
                                .map(|c| format!("@{}", c.alias))
                                .collect::<Vec<_>>()
                                .join(", ")
                        })
                        .unwrap_or_default();
                    no_model(
                        reference,
                        &if known.is_empty() {
                            "no alias of that name (none is set: `gaitcast model alias set NAME MODEL`)".to_owned()
                        } else {
                            format!("no alias of that name (aliases: {known})")
                        },
                    )
                })?;
                (
                    ModelId::new(&change.model_id)?,
                    Resolution::ByAlias {
                        alias: alias.clone(),
                        set_at: change.set_at,
                        note: change.note,
                    },
                )
            }
        };
        let entry = self.model(&model_id)?.ok_or_else(|| {
            no_model(
                reference,
                &format!("model {model_id} vanished from the catalog"),
            )
        })?;
        Ok(Resolved { entry, how })
    }

    /// Every model `reference` names: for `experiment:model` each fold's model of it (through
    /// `experiment_runs`, by id), otherwise the one model [`Registry::resolve_model`] gives.
    /// Never empty: nothing matching is [`RegistryError::NoModel`].
    pub fn models_matching(&self, reference: &ModelRef) -> Result<Vec<ModelEntry>> {
        match reference {
            ModelRef::Of { experiment, model } => {
                let sql = format!(
                    "{MODEL_COLUMNS} JOIN experiment_runs AS e USING (run_id) \
                     WHERE e.experiment = ? AND m.model = ? ORDER BY m.model_id"
                );
                let models =
                    self.models_where(&sql, &[experiment, model], "list an experiment's models")?;
                if models.is_empty() {
                    return Err(no_model(
                        reference,
                        &format!("experiment {experiment:?} has no model {model:?}"),
                    ));
                }
                Ok(models)
            }
            ModelRef::IdPrefix(_) | ModelRef::Best | ModelRef::Alias(_) => {
                Ok(vec![self.resolve_model(reference)?.entry])
            }
        }
    }

    /// δ of `experiment` (see the [module docs](self)) on the curve of `model`, or, without
    /// one, of its first network model by name (a random forest is never the default).
    ///
    /// An experiment with no macro AUROC rows for that model in its done runs gives
    /// [`RegistryError::NoDelta`] naming the experiment (and the model when one was asked).
    pub fn delta(
        &self,
        experiment: impl IdArg<ExperimentName>,
        model: Option<&str>,
    ) -> Result<Delta> {
        let experiment = experiment.into_id()?;
        // Per (model, offset, user): the mean over that user's seeds; then over users.
        const CURVE: &str = "SELECT model, \"offset\", avg(v) AS auroc FROM (\
             SELECT m.model, m.\"offset\", m.\"user\", avg(m.value) AS v \
             FROM experiment_metrics m JOIN runs r USING (run_id) \
             WHERE m.experiment = ? AND m.metric = 'auroc' AND m.class = 'macro' \
             AND m.status = 'done' AND m.value IS NOT NULL \
             AND (m.dataset IS NULL OR r.dataset IS NULL \
                  OR m.dataset = regexp_extract(rtrim(r.dataset, '/'), '[^/]+$')) {filter} \
             GROUP BY ALL) GROUP BY model, \"offset\" ORDER BY model, \"offset\"";
        let result = match model {
            Some(model) => self.select(
                &CURVE.replace("{filter}", "AND m.model = ?"),
                &[&experiment, &model],
                "read an experiment's AUROC curve",
            )?,
            None => self.select(
                &CURVE.replace("{filter}", "AND m.arch <> 'random-forest'"),
                &[&experiment],
                "read an experiment's AUROC curve",
            )?,
        };
        let no_delta = || RegistryError::NoDelta {
            experiment: experiment.to_string(),
            model: model.map(str::to_owned),
        };
        let Some(chosen) = result.rows.first().and_then(|row| text(&row[0])) else {
            return Err(no_delta());
        };
        let (mut offsets, mut curve) = (Vec::new(), Vec::new());
        for row in &result.rows {
            if text(&row[0]).as_deref() != Some(chosen.as_str()) {
                continue;
            }
            let Some(offset) = row[1].as_i64().and_then(|o| i32::try_from(o).ok()) else {
                continue;
            };
            offsets.push(offset);
            curve.push(row[2].as_f64());
        }
        let best = match gaitcast_eval::select_delta(&offsets, &curve) {
            Ok(best) => best,
            Err(gaitcast_eval::EvalError::Empty { .. })
            | Err(gaitcast_eval::EvalError::NoEligibleOffset { .. }) => return Err(no_delta()),
            Err(error) => {
                return Err(RegistryError::Db {
                    path: self.db.clone(),
                    what: format!("choose δ of experiment {experiment:?}"),
                    message: error.to_string(),
                });
            }
        };
        let runs = self.select(
            "SELECT count(DISTINCT run_id) FROM experiment_metrics \
             WHERE experiment = ? AND model = ? AND status = 'done'",
            &[&experiment, &chosen],
            "count an experiment's done runs of one model",
        )?;
        let runs = runs
            .rows
            .first()
            .and_then(|row| row[0].as_i64())
            .and_then(|n| usize::try_from(n).ok())
            .unwrap_or(0);
        Ok(Delta {
            experiment,
            model: chosen,
            offset: i64::from(best.offset),
            auroc: best.auroc,
            runs,
        })
    }

    /// δ for a resolved model: of the experiment the reference named (else the one that
    /// computed the model), on the model's own curve.
    pub fn delta_of_model(&self, resolved: &Resolved) -> Result<Delta> {
        self.delta(resolved.experiment(), Some(&resolved.entry.model))
    }

    /// The best-ranked model under `filter`, with its mean AUROC.
    fn best(&self, filter: &str, params: &[&dyn ToSql]) -> Result<Option<(ModelId, f64)>> {
        let sql = RANKED.replace("{filter}", filter);
        let result = self.select(&sql, params, "rank the models")?;
        let Some(row) = result.rows.first() else {
            return Ok(None);
        };
        let Some(id) = text(&row[0]) else {
            return Ok(None);
        };
        Ok(Some((
            ModelId::new(id)?,
            row[1].as_f64().unwrap_or(f64::NAN),
        )))
    }

    /// The one model whose id starts with `prefix`.
    fn one_by_prefix(&self, reference: &ModelRef, prefix: &str) -> Result<ModelId> {
        let result = self.select(
            "SELECT model_id FROM models WHERE starts_with(model_id, ?) ORDER BY 1",
            &[&prefix],
            "find models by id prefix",
        )?;
        let mut ids: Vec<String> = result.rows.iter().filter_map(|row| text(&row[0])).collect();
        match ids.len() {
            1 => ModelId::new(ids.remove(0)),
            0 => Err(no_model(
                reference,
                "no model id starts with it (the models table lists them)",
            )),
            _ => Err(RegistryError::AmbiguousModel {
                reference: reference.to_string(),
                matches: ids,
            }),
        }
    }
}

fn no_model(reference: &ModelRef, detail: &str) -> RegistryError {
    RegistryError::NoModel {
        reference: reference.to_string(),
        detail: detail.to_owned(),
    }
}
