//! Pre-declared comparisons (`compare:`): which model is tested against which, in which
//! direction, on which metric and offset.
//!
//! A comparison is an analysis choice made before the results are seen, so that the report's
//! test is the one that was planned: it tests exactly the declared pairs in the declared
//! direction and corrects for the declared family (Holm); any other pair it shows is
//! exploratory. The declarations are not part of any run's identity (a run computes the same
//! thing whatever is later tested on it), so adding or changing `compare:` never changes a
//! [`crate::RunId`].
//!
//! ```yaml
//! compare:
//!   - { model: tcn, against: rf, alternative: greater }   # offset 0, metric auroc (macro)
//!   - { model: tcn, against: transformer, alternative: two-sided, offset: -10 }
//! ```

use crate::error::Problems;
use crate::model::Arch;
use crate::path::FieldPath;
use crate::raw::{RawAlternative, RawCompare, RawMetric};
use crate::spec::{Model, StorePredictions};

/// The alternative hypothesis about the per-user differences `model − against`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Alternative {
    /// `model` scores higher than `against`.
    Greater,
    /// `model` scores lower than `against`.
    Less,
    /// The two differ, in either direction.
    TwoSided,
}

impl Alternative {
    /// The spelling in the spec (`greater`, `less`, `two-sided`).
    pub fn name(self) -> &'static str {
        match self {
            Alternative::Greater => "greater",
            Alternative::Less => "less",
            Alternative::TwoSided => "two-sided",
        }
    }
}

/// The per-user metric a comparison tests (class `macro` in the registry's `metrics`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CompareMetric {
    /// Macro one-vs-rest AUROC (`metric = 'auroc'`).
    Auroc,
    /// Accuracy of the argmax estimate (`metric = 'accuracy'`): offset 0 and the
    /// `store-predictions` offsets only, where runs compute it.
    Accuracy,
}

impl CompareMetric {
    /// The name in the spec and in the registry's `metric` column.
    pub fn name(self) -> &'static str {
        match self {
            CompareMetric::Auroc => "auroc",
            CompareMetric::Accuracy => "accuracy",
        }
    }
}

/// One declared comparison: `model` against `against`, per user, paired.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Comparison {
    pub model: String,
    pub against: String,
    pub alternative: Alternative,
    /// Target-window offset in samples (0: the current time k).
    pub offset: i64,
    pub metric: CompareMetric,
}

/// Checks the raw `compare:` list against the models and the target window; problems are
/// located at `compare[i].<field>`.
pub(crate) fn check(
    raw: &[RawCompare],
    models: &[Model],
    target_half: i64,
    store: &StorePredictions,
    p: &mut Problems,
) -> Vec<Comparison> {
    let at = FieldPath::root().key("compare");
    let names: Vec<&str> = models.iter().map(|m| m.name.as_str()).collect();
    let arch = |name: &str| {
        models
            .iter()
            .find(|m| m.name == name)
            .map(|m| m.spec.arch())
    };
    let mut out: Vec<Comparison> = Vec::new();
    for (i, c) in raw.iter().enumerate() {
        let here = at.index(i);
        for (field, name) in [("model", &c.model), ("against", &c.against)] {
            if !names.contains(&name.as_str()) {
                p.push(
                    here.key(field),
                    format!("no model named `{name}` (models: {})", names.join(", ")),
                );
            }
        }
        if c.model == c.against {
            p.push(
                here.key("against"),
                format!("model `{}` cannot be compared against itself", c.model),
            );
        }
        let n = target_half;
        if c.offset < -n || c.offset > n {
            p.push(
                here.key("offset"),
                format!(
                    "offset {} is outside the target window [-{n}, {n}]",
                    c.offset
                ),
            );
        } else if c.offset != 0 {
            for name in [&c.model, &c.against] {
                if arch(name) == Some(Arch::RandomForest) {
                    p.push(
                        here.key("offset"),
                        format!(
                            "model `{name}` is a random-forest, which estimates only offset 0, not {}",
                            c.offset
                        ),
                    );
                }
            }
        }
        let metric = match c.metric {
            RawMetric::Auroc => CompareMetric::Auroc,
            RawMetric::Accuracy => CompareMetric::Accuracy,
        };
        if metric == CompareMetric::Accuracy && c.offset != 0 && !store.offsets.contains(&c.offset)
        {
            p.push(
                here.key("metric"),
                format!(
                    "accuracy is computed at offset 0 and the store-predictions offsets only, not at {}",
                    c.offset
                ),
            );
        }
        let alternative = match c.alternative {
            RawAlternative::Greater => Alternative::Greater,
            RawAlternative::Less => Alternative::Less,
            RawAlternative::TwoSided => Alternative::TwoSided,
        };
        // The same pair on the same metric and offset, in either order, is one hypothesis:
        // declaring it twice would count it twice in the Holm family.
        if let Some(j) = out.iter().position(|o| {
            o.metric == metric
                && o.offset == c.offset
                && ((o.model == c.model && o.against == c.against)
                    || (o.model == c.against && o.against == c.model))
        }) {
            p.push(
                here.clone(),
                format!(
                    "`{}` against `{}` ({} at offset {}) is already declared in compare[{j}]",
                    c.model,
                    c.against,
                    metric.name(),
                    c.offset
                ),
            );
        }
        out.push(Comparison {
            model: c.model.clone(),
            against: c.against.clone(),
            alternative,
            offset: c.offset,
            metric,
        });
    }
    out
}
