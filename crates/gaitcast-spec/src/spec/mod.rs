//! The validated experiment: [`Spec`], built only by parsing and checking a file.
//!
//! [`Spec::parse`] reads the YAML into raw serde structs, then checks everything that can be checked
//! without the data: ranges, lengths, sweep keys, protocol settings. What needs the dataset
//! (features, users, sequence counts and lengths) is checked by [`Spec::validate_against`] with
//! [`DatasetFacts`] that the runner takes from the dataset manifest; [`Spec::plan`] does that
//! check itself before it expands runs. Every problem is located at its line and field.

mod facts;
mod protocol;
mod types;
mod validate;

pub use facts::{DatasetFacts, SequenceFacts};
pub use protocol::{ArmKind, DayGroups, DaysProtocol, DeltaSource, Protocol, Update};
pub use types::{
    DatasetRef, Edge, Folds, MAX_TARGET_HALF, Model, SequenceSelection, StorePredictions,
    TestDatasetRef, Window,
};

use crate::compare::Comparison;
use crate::days_tests::DaysTests;
use crate::de::{from_value, plain_message, strip_position};
use crate::error::{self, SpecError};
use crate::path::FieldPath;
use crate::raw::RawSpec;
use crate::source::SourceMap;
use crate::sweep::Variant;
use serde_yaml::Value as Yaml;
use std::collections::BTreeMap;
use std::path::Path;
use validate::validate;

/// A checked experiment. Only [`Spec::parse`] and [`Spec::load`] make one, so every `Spec`
/// has passed validation; only a `Spec` can be planned.
#[derive(Debug, Clone)]
pub struct Spec {
    source: SourceMap,
    name: String,
    description: String,
    dataset: DatasetRef,
    test_dataset: Option<TestDatasetRef>,
    window: Window,
    folds: Folds,
    seeds: Vec<u64>,
    models: Vec<Model>,
    variants: Vec<Variant>,
    protocol: Protocol,
    store: StorePredictions,
    /// Declared comparisons; an analysis choice, not part of any run's identity.
    compare: Vec<Comparison>,
    /// Declared tests of the self-labelling days; an analysis choice as `compare`.
    days_tests: Option<DaysTests>,
    /// What a cluster task of each model asks for; an execution choice, not part of any run's
    /// identity.
    resources: BTreeMap<String, Resources>,
    /// Recipe selection inside the training users, per model (`select:`).
    select: Vec<(String, crate::select::Selection)>,
    /// Successive halving of the sweep's variants (`sweep.halving`); an execution choice, not
    /// part of any run's identity.
    halving: Option<Halving>,
}

/// Successive halving (ASHA's rule, run synchronously per bracket): within each outer fold and
/// seed, every variant of a swept network model trains to `min_epochs`; the best `1/eta` by
/// validation loss (on the fold's training users only) go on to `min_epochs · eta`, and so on;
/// the last rung's survivors train to their end. A variant left behind is recorded `stopped`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Halving {
    pub min_epochs: usize,
    pub eta: usize,
}

/// What one cluster task of a model asks the scheduler for (`resources: { tcn: { cpus: 2,
/// mem-mb: 4096, time-min: 90 } }`); unset fields take the executor's per-architecture default.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Resources {
    pub cpus: Option<u32>,
    pub mem_mb: Option<u64>,
    pub time_min: Option<u64>,
}

impl Spec {
    /// Reads and checks the spec file at `path`; messages name the file as given.
    pub fn load(path: &Path) -> Result<Spec, SpecError> {
        let text = std::fs::read_to_string(path).map_err(|source| SpecError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Spec::parse(&text, &path.display().to_string())
    }

    /// Parses and checks `text`; `file` names it in messages.
    pub fn parse(text: &str, file: &str) -> Result<Spec, SpecError> {
        let source = SourceMap::build(file, text);
        let doc: Yaml = serde_yaml::from_str(text).map_err(|e| syntax_error(&source, &e))?;
        if matches!(doc, Yaml::Null) {
            return Err(error::at(
                &source,
                1,
                1,
                "the file is empty: an experiment needs name, dataset, seeds and models".into(),
            ));
        }
        let raw: RawSpec = from_value(doc, &FieldPath::root())
            .map_err(|(path, message)| error::located(&source, vec![(path, message)]))?;
        validate(raw, source)
    }

    pub fn file(&self) -> &str {
        self.source.file()
    }
    pub fn name(&self) -> &str {
        &self.name
    }
    pub fn description(&self) -> &str {
        &self.description
    }
    pub fn dataset(&self) -> &DatasetRef {
        &self.dataset
    }
    pub fn test_dataset(&self) -> Option<&TestDatasetRef> {
        self.test_dataset.as_ref()
    }
    pub fn window(&self) -> Window {
        self.window
    }
    pub fn folds(&self) -> &Folds {
        &self.folds
    }
    pub fn seeds(&self) -> &[u64] {
        &self.seeds
    }
    /// The models as written, in file order.
    pub fn models(&self) -> &[Model] {
        &self.models
    }
    /// Every model configuration after sweep expansion: models in file order, each model's
    /// variants in sweep order.
    pub fn variants(&self) -> &[Variant] {
        &self.variants
    }
    pub fn protocol(&self) -> &Protocol {
        &self.protocol
    }
    pub fn store_predictions(&self) -> &StorePredictions {
        &self.store
    }
    /// The resources a cluster task of `model` asks for (`resources:`), if the spec says.
    pub fn resources(&self, model: &str) -> Option<&Resources> {
        self.resources.get(model)
    }

    /// The declared comparisons (`compare:`), in file order; empty when none are declared.
    /// The recipe selection of `model` (`select:`), if it has one.
    pub fn selection(&self, model: &str) -> Option<&crate::select::Selection> {
        self.select.iter().find(|(m, _)| m == model).map(|(_, s)| s)
    }

    /// Successive halving of the sweep (`sweep.halving`), if the spec asks for it.
    pub fn halving(&self) -> Option<Halving> {
        self.halving
    }

    pub fn comparisons(&self) -> &[Comparison] {
        &self.compare
    }

    /// The declared tests of the self-labelling days (`days-tests:`), when there are some.
    pub fn days_tests(&self) -> Option<&DaysTests> {
        self.days_tests.as_ref()
    }

    pub(crate) fn source(&self) -> &SourceMap {
        &self.source
    }
}

/// " with tcn.lr = 0.001" for a swept variant, else nothing.
pub(crate) fn sweep_note(v: &Variant) -> String {
    if v.sweep.is_empty() {
        return String::new();
    }
    let parts: Vec<String> = v.sweep.iter().map(|(k, x)| format!("{k} = {x}")).collect();
    format!(", with {}", parts.join(", "))
}

fn syntax_error(source: &SourceMap, e: &serde_yaml::Error) -> SpecError {
    let text = e.to_string();
    if text.contains("duplicate entry")
        && let Some((path, pos)) = source.first_duplicate()
    {
        let first = source.exact(path).map(|p| p.line).unwrap_or(1);
        return error::located_at(
            source,
            path.clone(),
            *pos,
            format!("duplicate key (first written on line {first})"),
        );
    }
    let (line, column) = e
        .location()
        .map(|l| (l.line(), l.column()))
        .unwrap_or((1, 1));
    error::at(
        source,
        line,
        column,
        format!("YAML syntax: {}", plain_message(&strip_position(&text))),
    )
}
