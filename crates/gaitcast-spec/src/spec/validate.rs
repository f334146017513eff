//! Checking a raw spec into a [`Spec`]: every block's ranges, lengths and combinations, with
//! every problem located and reported at once.

use super::{
    ArmKind, DatasetRef, DayGroups, DaysProtocol, DeltaSource, Edge, Folds, MAX_TARGET_HALF, Model,
    Protocol, Resources, SequenceSelection, Spec, StorePredictions, TestDatasetRef, Update, Window,
};
use crate::check;
use crate::compare::{self, Comparison};
use crate::days_tests::{self, DaysTests};
use crate::error::{self, Problems, SpecError};
use crate::model::{Arch, ModelSpec};
use crate::path::FieldPath;
use crate::raw::{
    RawArm, RawDelta, RawEdge, RawFolds, RawGroups, RawKeep, RawNewUsersFrom, RawProtocol,
    RawSequences, RawSpec, RawUpdate,
};
use crate::source::SourceMap;
use crate::sweep::{self, Variant};
use serde_yaml::Value as Yaml;
use std::collections::{BTreeMap, BTreeSet};

pub(super) fn validate(raw: RawSpec, source: SourceMap) -> Result<Spec, SpecError> {
    let mut p = Problems::default();

    check::identifier(
        &mut p,
        &FieldPath::root().key("name"),
        "experiment name",
        &raw.name,
    );
    let dataset = check_dataset(&raw, &mut p);
    let test_dataset = check_test_dataset(&raw, &mut p);
    let window = check_window(&raw, &mut p);
    let n = window.target_half as i64;
    let folds = check_folds(raw.folds.as_ref(), raw.test_dataset.is_some(), &mut p);
    check_seeds(&raw, &mut p);
    let (models, variants) = check_models(&raw, &mut p);
    let protocol = check_protocol(&raw, n, &variants, &mut p);
    let select = check_select(&raw, &models, &variants, &protocol, &mut p);
    check_days_sources(&raw, &protocol, &mut p);
    let store = check_store(&raw, n, &mut p);
    let compare = check_compare(&raw, &models, n, &store, &protocol, &mut p);
    let days_tests = check_days_tests(&raw, &protocol, &mut p);
    let resources = check_resources(&raw, &models, &mut p);
    let halving = check_halving(&raw, &variants, &protocol, &mut p);

    if !p.is_empty() {
        return Err(error::located(&source, p.into_vec()));
    }
    Ok(Spec {
        source,
        name: raw.name,
        description: raw.description,
        dataset,
        test_dataset,
        window,
        folds,
        seeds: raw.seeds,
        models,
        variants,
        protocol,
        store,
        compare,
        days_tests,
        resources,
        select,
        halving,
    })
}

/// `sweep.halving`: at least one epoch to the first rung, a factor of at least 2, under
/// cross-validation, over a network model with at least two variants.
fn check_halving(
    raw: &RawSpec,
    variants: &[Variant],
    protocol: &Protocol,
    p: &mut Problems,
) -> Option<super::Halving> {
    let h = raw.sweep.as_ref()?.halving.as_ref()?;
    let at = FieldPath::root().key("sweep").key("halving");
    let before = p.len();
    if h.min_epochs < 1 {
        p.push(
            at.key("min-epochs"),
            format!("min-epochs must be at least 1, got {}", h.min_epochs),
        );
    }
    if h.eta < 2 {
        p.push(
            at.key("eta"),
            format!(
                "eta must be at least 2 (keep 1/eta per rung), got {}",
                h.eta
            ),
        );
    }
    if !matches!(protocol, Protocol::CrossValidation) {
        p.push(
            at.clone(),
            "halving works with protocol: cross-validation (it ranks variants per outer fold)",
        );
    }
    let swept_network = variants.iter().any(|v| {
        v.spec.training().is_some()
            && variants
                .iter()
                .filter(|w| w.model == v.model && !w.sweep.is_empty())
                .count()
                >= 2
    });
    if !swept_network {
        p.push(
            at.clone(),
            "halving needs a network model (tcn, transformer) with at least two sweep variants",
        );
    }
    (p.len() == before).then_some(super::Halving {
        min_epochs: h.min_epochs as usize,
        eta: h.eta as usize,
    })
}

/// `dataset`: a path and a list of distinct features.
fn check_dataset(raw: &RawSpec, p: &mut Problems) -> DatasetRef {
    let ds = FieldPath::root().key("dataset");
    if raw.dataset.path.trim().is_empty() {
        p.push(ds.key("path"), "dataset path must not be empty");
    }
    if raw.dataset.features.is_empty() {
        p.push(
            ds.key("features"),
            "features must list at least one feature",
        );
    }
    if let Some((i, f)) = check::first_duplicate(&raw.dataset.features) {
        p.push(
            ds.key("features").index(i),
            format!("feature `{f}` is listed twice"),
        );
    }
    DatasetRef {
        path: raw.dataset.path.clone(),
        features: raw.dataset.features.clone(),
    }
}

/// `test-dataset`, when there is one: a path.
fn check_test_dataset(raw: &RawSpec, p: &mut Problems) -> Option<TestDatasetRef> {
    raw.test_dataset.as_ref().map(|t| {
        if t.path.trim().is_empty() {
            p.push(
                FieldPath::root().key("test-dataset").key("path"),
                "test-dataset path must not be empty",
            );
        }
        TestDatasetRef {
            path: t.path.clone(),
        }
    })
}

/// `window`: the target half-width N within [0, [`MAX_TARGET_HALF`]] and the edge rule.
fn check_window(raw: &RawSpec, p: &mut Problems) -> Window {
    let w = FieldPath::root().key("window");
    let target_half = check::at_least(
        p,
        &w.key("target-half"),
        "target-half",
        raw.window.target_half,
        0,
    );
    if target_half > MAX_TARGET_HALF {
        p.push(
            w.key("target-half"),
            format!("target-half must be <= {MAX_TARGET_HALF}, got {target_half}"),
        );
    }
    Window {
        target_half,
        edge: match raw.window.edge {
            RawEdge::FullWindow => Edge::FullWindow,
            RawEdge::PadStart => Edge::PadStart,
        },
    }
}

/// `seeds`: at least one, none twice.
fn check_seeds(raw: &RawSpec, p: &mut Problems) {
    let root = FieldPath::root();
    if raw.seeds.is_empty() {
        p.push(root.key("seeds"), "seeds must list at least one seed");
    }
    if let Some((i, s)) = check::first_duplicate(&raw.seeds) {
        p.push(
            root.key("seeds").index(i),
            format!("seed {s} is listed twice"),
        );
    }
}

/// `models`, then their sweep variants (none when a model entry has a problem).
fn check_models(raw: &RawSpec, p: &mut Problems) -> (Vec<Model>, Vec<Variant>) {
    let root = FieldPath::root();
    let mut models = Vec::new();
    let mut models_ok = true;
    if raw.models.is_empty() {
        p.push(root.key("models"), "models must define at least one model");
    }
    for (key, value) in &raw.models {
        let Yaml::String(name) = key else {
            p.push(
                root.key("models"),
                format!(
                    "model names must be strings, got {}",
                    crate::model::describe(key)
                ),
            );
            models_ok = false;
            continue;
        };
        let at = root.key("models").key(name);
        check::identifier(p, &at, "model name", name);
        match ModelSpec::parse(value) {
            Ok(spec) => models.push(Model {
                name: name.clone(),
                spec,
            }),
            Err(problems) => {
                models_ok = false;
                for (rel, msg) in problems.into_vec() {
                    p.push(at.join(&rel), msg);
                }
            }
        }
    }
    let variants = if models_ok {
        let pairs: Vec<(String, ModelSpec)> = models
            .iter()
            .map(|m| (m.name.clone(), m.spec.clone()))
            .collect();
        sweep::expand(raw.sweep.as_ref(), &pairs, p)
    } else {
        Vec::new()
    };
    (models, variants)
}

/// `select`: checked like model entries, only under cross-validation and never on a swept
/// model.
fn check_select(
    raw: &RawSpec,
    models: &[Model],
    variants: &[Variant],
    protocol: &Protocol,
    p: &mut Problems,
) -> Vec<(String, crate::select::Selection)> {
    let root = FieldPath::root();
    let select = crate::select::check(raw.select.as_ref(), &raw.models, models, p);
    if !select.is_empty() && !matches!(protocol, Protocol::CrossValidation) {
        p.push(
            root.key("select"),
            "select works with protocol: cross-validation (each outer fold chooses inside its training users)",
        );
    }
    for (model, _) in &select {
        if variants
            .iter()
            .any(|v| &v.model == model && !v.sweep.is_empty())
        {
            p.push(
                root.key("select").key("candidates").key(model),
                format!("{model} is swept and selected: choose one (a sweep compares variants on the test users, select chooses inside the training users)"),
            );
        }
    }
    select
}

/// Where the self-labelling days take their users from: the test dataset only with
/// `new-users-from: test-dataset` (which needs one), and no folds but leave-one-user-out.
fn check_days_sources(raw: &RawSpec, protocol: &Protocol, p: &mut Problems) {
    let root = FieldPath::root();
    match (protocol, &raw.test_dataset) {
        (Protocol::SelfLabellingDays(d), Some(_)) if !d.new_users_from_test => p.push(
            root.key("test-dataset"),
            "a self-labelling protocol takes its new users from the test dataset only with new-users-from: test-dataset",
        ),
        (Protocol::SelfLabellingDays(d), None) if d.new_users_from_test => p.push(
            root.key("protocol")
                .key("self-labelling-days")
                .key("new-users-from"),
            "new-users-from: test-dataset needs a test-dataset (the recordings of the new users)",
        ),
        _ => {}
    }
    if let (Protocol::SelfLabellingDays(_), Some(f)) = (protocol, &raw.folds)
        && !matches!(f, RawFolds::LeaveOneUserOut)
    {
        p.push(
            root.key("folds"),
            "self-labelling-days makes each new user the test user in turn: remove folds or use leave-one-user-out",
        );
    }
}

/// `store-predictions`: offsets inside the target window, none twice; nothing stored has one
/// canonical form.
fn check_store(raw: &RawSpec, n: i64, p: &mut Problems) -> StorePredictions {
    match &raw.store_predictions {
        None => StorePredictions::none(),
        Some(s) => {
            let at = FieldPath::root().key("store-predictions");
            for (i, &o) in s.offsets.iter().enumerate() {
                if o < -n || o > n {
                    p.push(
                        at.key("offsets").index(i),
                        format!("offset {o} is outside the target window [-{n}, {n}]"),
                    );
                }
            }
            if let Some((i, o)) = check::first_duplicate(&s.offsets) {
                p.push(
                    at.key("offsets").index(i),
                    format!("offset {o} is listed twice"),
                );
            }
            let sequences = match s.sequences {
                RawSequences::All => SequenceSelection::All,
                RawSequences::None => SequenceSelection::None,
                RawSequences::First => SequenceSelection::First,
            };
            let mut offsets = s.offsets.clone();
            offsets.sort_unstable();
            offsets.dedup();
            if sequences == SequenceSelection::None || offsets.is_empty() {
                // Nothing is stored either way; one canonical form keeps run ids equal.
                StorePredictions::none()
            } else {
                StorePredictions { offsets, sequences }
            }
        }
    }
}

/// `compare`: the declared comparisons, for cross-validation only.
fn check_compare(
    raw: &RawSpec,
    models: &[Model],
    n: i64,
    store: &StorePredictions,
    protocol: &Protocol,
    p: &mut Problems,
) -> Vec<Comparison> {
    if !raw.compare.is_empty() && matches!(protocol, Protocol::SelfLabellingDays(_)) {
        p.push(
            FieldPath::root().key("compare"),
            "compare is for cross-validation: the self-labelling days are compared per arm and day",
        );
    }
    compare::check(&raw.compare, models, n, store, p)
}

/// `days-tests`: the declared tests of the days, for the self-labelling days only.
fn check_days_tests(raw: &RawSpec, protocol: &Protocol, p: &mut Problems) -> Option<DaysTests> {
    match (&raw.days_tests, protocol) {
        (None, _) => None,
        (Some(t), Protocol::SelfLabellingDays(d)) => Some(days_tests::check(t, d, p)),
        (Some(_), Protocol::CrossValidation) => {
            p.push(
                FieldPath::root().key("days-tests"),
                "days-tests is for the self-labelling days: use compare for cross-validation",
            );
            None
        }
    }
}

/// `resources`: per model of the spec, counts of at least 1.
fn check_resources(
    raw: &RawSpec,
    models: &[Model],
    p: &mut Problems,
) -> BTreeMap<String, Resources> {
    let mut resources = BTreeMap::new();
    for (model, r) in &raw.resources {
        let at = FieldPath::root().key("resources").key(model);
        if !models.iter().any(|m| &m.name == model) {
            p.push(
                at.clone(),
                format!("resources for `{model}`, which is not a model of this spec"),
            );
        }
        let count = |p: &mut Problems, key: &str, v: Option<i64>| {
            v.map(|v| check::at_least(p, &at.key(key), key, v, 1) as u64)
        };
        resources.insert(
            model.clone(),
            Resources {
                cpus: count(p, "cpus", r.cpus).map(|v| u32::try_from(v).unwrap_or(u32::MAX)),
                mem_mb: count(p, "mem-mb", r.mem_mb),
                time_min: count(p, "time-min", r.time_min),
            },
        );
    }
    resources
}

/// `external`: the spec has a `test-dataset`, so an explicit split may leave `test` empty
/// ("train on all of A, test on B").
fn check_folds(raw: Option<&RawFolds>, external: bool, p: &mut Problems) -> Folds {
    let at = FieldPath::root().key("folds");
    match raw {
        None | Some(RawFolds::LeaveOneUserOut) => Folds::LeaveOneUserOut,
        Some(RawFolds::KFold { k, seed }) => Folds::KFold {
            k: check::at_least(p, &at.key("k-fold").key("k"), "k", *k, 2),
            seed: *seed,
        },
        Some(RawFolds::LeaveOneUserOutSubset { test_users }) => {
            let at = at.key("leave-one-user-out-subset").key("test-users");
            if test_users.is_empty() {
                p.push(at.clone(), "test-users must list at least one user");
            }
            if let Some((i, u)) = check::first_duplicate(test_users) {
                p.push(at.index(i), format!("user `{u}` is listed twice"));
            }
            Folds::LeaveOneUserOutSubset {
                test_users: test_users.clone(),
            }
        }
        Some(RawFolds::Explicit { train, test }) => {
            let at = at.key("explicit");
            for (side, list) in [("train", train), ("test", test)] {
                if list.is_empty() && !(side == "test" && external) {
                    p.push(
                        at.key(side),
                        if side == "test" {
                            "test must list at least one user (or the spec names a test-dataset)"
                                .to_string()
                        } else {
                            format!("{side} must list at least one user")
                        },
                    );
                }
                if let Some((i, u)) = check::first_duplicate(list) {
                    p.push(at.key(side).index(i), format!("user `{u}` is listed twice"));
                }
            }
            for (i, u) in test.iter().enumerate() {
                if train.contains(u) {
                    p.push(
                        at.key("test").index(i),
                        format!("user `{u}` is in both train and test"),
                    );
                }
            }
            Folds::Explicit {
                train: train.clone(),
                test: test.clone(),
            }
        }
    }
}

fn check_protocol(raw: &RawSpec, n: i64, variants: &[Variant], p: &mut Problems) -> Protocol {
    let d = match &raw.protocol {
        None | Some(RawProtocol::CrossValidation) => return Protocol::CrossValidation,
        Some(RawProtocol::SelfLabellingDays(d)) => d,
    };
    let at = FieldPath::root().key("protocol").key("self-labelling-days");
    let days = check::at_least(p, &at.key("days"), "days", d.days, 1);
    let sequences_per_day = check::at_least(
        p,
        &at.key("sequences-per-day"),
        "sequences-per-day",
        d.sequences_per_day,
        1,
    );
    let orderings = check::at_least(p, &at.key("orderings"), "orderings", d.orderings, 1);
    if let Some(list) = &d.new_users {
        if list.is_empty() {
            p.push(
                at.key("new-users"),
                "new-users must list at least one user (or be left out for all)",
            );
        }
        if let Some((i, u)) = check::first_duplicate(list) {
            p.push(
                at.key("new-users").index(i),
                format!("user `{u}` is listed twice"),
            );
        }
    }
    if d.arms.is_empty() {
        p.push(at.key("arms"), "arms must list at least one arm");
    }
    let arms: Vec<ArmKind> = d
        .arms
        .iter()
        .map(|a| match a {
            RawArm::GroundTruth => ArmKind::GroundTruth,
            RawArm::SelfLabel => ArmKind::SelfLabel,
            RawArm::SelfLabelWalking => ArmKind::SelfLabelWalking,
            RawArm::Unlabelled => ArmKind::Unlabelled,
            RawArm::Thresholded => ArmKind::Thresholded,
        })
        .collect();
    if let Some((i, a)) = check::first_duplicate(&arms) {
        p.push(
            at.key("arms").index(i),
            format!("arm `{}` is listed twice", a.name()),
        );
    }
    if !(d.threshold > 0.0 && d.threshold <= 1.0) {
        p.push(
            at.key("threshold"),
            format!("threshold must be in (0, 1], got {}", d.threshold),
        );
    }
    let delta = match &d.delta {
        RawDelta::Offset(o) => {
            if *o < -n || *o > n {
                p.push(
                    at.key("delta"),
                    format!("delta must be in [-{n}, {n}] (the target window), got {o}"),
                );
            }
            DeltaSource::Offset(*o)
        }
        RawDelta::Day0Validation => DeltaSource::Day0Validation,
        RawDelta::FromExperiment(name) => {
            check::identifier(
                p,
                &at.key("delta").key("from-experiment"),
                "experiment name",
                name,
            );
            DeltaSource::FromExperiment(name.clone())
        }
    };
    let update = match d.update {
        RawUpdate::Retrain => Update::Retrain,
        RawUpdate::FineTune => Update::FineTune {
            epochs: check::at_least(
                p,
                &at.key("fine-tune-epochs"),
                "fine-tune-epochs",
                d.fine_tune_epochs,
                1,
            ),
            lr: check::positive(p, &at.key("fine-tune-lr"), "fine-tune-lr", d.fine_tune_lr),
            keep_last: d.fine_tune_keep == RawKeep::Last,
        },
    };
    let labels_with_model = arms.iter().any(|a| a.uses_delta());
    let mut reported = BTreeSet::new();
    for v in variants {
        if v.spec.arch() != Arch::RandomForest || !reported.insert(v.model.clone()) {
            continue;
        }
        if let (true, DeltaSource::Offset(o)) = (labels_with_model, &delta)
            && *o != 0
        {
            p.push(
                FieldPath::root().key("models").key(&v.model),
                format!(
                    "random-forest estimates only the current step (offset 0), so it cannot self-label at delta = {o}"
                ),
            );
        }
        if matches!(update, Update::FineTune { .. }) {
            p.push(
                at.key("update"),
                format!(
                    "model `{}` is a random-forest, which cannot be fine-tuned: use update: retrain",
                    v.model
                ),
            );
        }
    }
    let groups = match d.groups {
        RawGroups::Consecutive => DayGroups::Consecutive,
        RawGroups::StairPairs => {
            if sequences_per_day != 2 {
                p.push(
                    at.key("sequences-per-day"),
                    format!(
                        "groups: stair-pairs puts two sequences in every day (one with stair ascent, one with stair descent), got sequences-per-day = {sequences_per_day}"
                    ),
                );
            }
            DayGroups::StairPairs
        }
    };
    Protocol::SelfLabellingDays(DaysProtocol {
        days,
        groups,
        new_users_from_test: d.new_users_from == RawNewUsersFrom::TestDataset,
        sequences_per_day,
        orderings,
        new_users: d.new_users.clone(),
        arms,
        threshold: d.threshold,
        delta,
        update,
    })
}
