//! The validated experiment: [`Spec`], built only by parsing and checking a file.
//!
//! [`Spec::parse`] reads the YAML into raw serde structs, then checks everything that can be checked
//! without the data: ranges, lengths, sweep keys, protocol settings. What needs the dataset
//! (features, users, sequence counts and lengths) is checked by [`Spec::validate_against`] with
//! [`DatasetFacts`] that the runner takes from the dataset manifest; [`Spec::plan`] does that
//! check itself before it expands runs. Every problem is located at its line and field.

use crate::check;
use crate::compare::{self, Comparison};
use crate::days_tests::{self, DaysTests};
use crate::de::{from_value, plain_message, strip_position};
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
use std::path::Path;

/// The largest target-window half-width N accepted: 900 samples is 30 s at 30 Hz, far beyond
/// the paper's 2 s, and keeps a typo (`target-half: 6000`) from allocating gigabytes of logits.
pub const MAX_TARGET_HALF: usize = 900;

/// The dataset the models train on.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DatasetRef {
    /// Folder of the canonical dataset, relative to the workspace root (`data/hugadb-v1`).
    pub path: String,
    /// Input features, in model input order.
    pub features: Vec<String>,
}

/// A second dataset for external validation: every cross-validation run's model is also
/// scored on all of its users, with the same features.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TestDatasetRef {
    pub path: String,
}

/// How steps whose input window would begin before the sequence are treated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Edge {
    /// Only steps with a full input window are trained on and scored.
    FullWindow,
    /// Every step; the model sees the sequence start zero-padded.
    PadStart,
}

impl Edge {
    pub fn name(self) -> &'static str {
        match self {
            Edge::FullWindow => "full-window",
            Edge::PadStart => "pad-start",
        }
    }
}

/// The target window −N..=N and the edge rule.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Window {
    pub target_half: usize,
    pub edge: Edge,
}

/// How users are split for cross-validation.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Folds {
    LeaveOneUserOut,
    /// `k` folds over the users shuffled with `seed` (the data crate's `k_fold_by_user`).
    KFold {
        k: usize,
        seed: u64,
    },
    Explicit {
        train: Vec<String>,
        test: Vec<String>,
    },
    /// Some of leave-one-user-out's folds: one per listed user, each trained on every other
    /// user of the dataset. Its runs are the very runs of `LeaveOneUserOut` for those users
    /// (same fold descriptor, same ids), so a subset computed first is never computed again.
    LeaveOneUserOutSubset {
        test_users: Vec<String>,
    },
}

/// What the self-labelling days protocol does with the new user's data each day (the paper's
/// Fig. 6). The one definition of the arms: the plan's [`crate::Arm`] carries an arm's
/// parameters and names its kind, and the registry stores this kind in `run.json` and the
/// catalog with the spelling of [`ArmKind::name`].
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum ArmKind {
    /// Adds the day's sequences with their true labels (the paper's upper reference).
    GroundTruth,
    /// Adds them labelled by the previous day's model at offset δ (Algorithm 1): every sample
    /// the suit recorded that hindsight reaches (all but the last |δ|), standing and turning
    /// included, since a suit cannot know which samples are walking.
    SelfLabel,
    /// Diagnostic: as `SelfLabel`, but only on the samples the ground-truth arm trains on (those
    /// with a walking label), so that label quality and sample choice can be told apart.
    SelfLabelWalking,
    /// Control: adds the day's sequences without any label, so a day trains (or fine-tunes) on
    /// the other users alone, as long as the other arms: what a later day gains without the
    /// new user's data.
    Unlabelled,
    /// As `SelfLabel`, keeping only samples whose pseudo-label probability is >= threshold.
    Thresholded,
}

impl ArmKind {
    /// The spelling in specs, `run.json` and the catalog.
    pub fn name(self) -> &'static str {
        match self {
            ArmKind::GroundTruth => "ground-truth",
            ArmKind::SelfLabel => "self-label",
            ArmKind::SelfLabelWalking => "self-label-walking",
            ArmKind::Unlabelled => "unlabelled",
            ArmKind::Thresholded => "thresholded",
        }
    }

    /// Whether the arm labels with the model at δ.
    pub fn uses_delta(self) -> bool {
        !matches!(self, ArmKind::GroundTruth | ArmKind::Unlabelled)
    }
}

/// Where δ, the offset used for self-labelling, comes from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DeltaSource {
    Offset(i64),
    /// Chosen inside each run by the day-0 model on its own validation sequences (a share of
    /// the training users' data): the best offset of their mean per-user AUROC curve. No model
    /// that chooses it has seen the new user, and the new user's data is not read.
    Day0Validation,
    /// The best offset of the named experiment (its target-window AUROC curve), which the
    /// runner looks up in the registry and passes to [`Spec::plan`].
    FromExperiment(String),
}

/// How a day's model is obtained from the previous one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Update {
    /// Train from scratch on the training users plus the new user's data so far.
    Retrain,
    /// Continue from the previous day's weights (and its input normalisation) for at most
    /// `epochs` epochs at learning rate `lr` on the same data as a retrain would use (the
    /// training users plus the new user's data so far); the model's other training settings
    /// (batch, crop, patience, validation users, …) apply. AdamW's state starts fresh each day.
    /// Day 0 trains from scratch. With `keep_last`, every one of the `epochs` runs and the last
    /// weights are kept (no early stopping against the other users' validation, which would
    /// keep the starting weights whenever adapting to the new user costs the others a little);
    /// otherwise the best epoch by validation loss, the starting weights included.
    FineTune {
        epochs: usize,
        lr: f64,
        keep_last: bool,
    },
}

/// How a new user's sequences are grouped into days.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DayGroups {
    /// The user's first `days × sequences-per-day` sequences by id, in adjacent groups.
    Consecutive,
    /// The paper's sequences hold all three modes; a HuGaDB file holds level walking and one
    /// stair direction. A group pairs the user's `i`-th recording with stair ascent and its
    /// `i`-th recording with stair descent (each list in id order), kept when the pair holds
    /// level walking too; the first `days` such pairs are the user's groups. A user with
    /// fewer pairs is not a new user.
    StairPairs,
}

impl DayGroups {
    /// The spelling in specs and run configs.
    pub fn name(self) -> &'static str {
        match self {
            DayGroups::Consecutive => "consecutive",
            DayGroups::StairPairs => "stair-pairs",
        }
    }

    /// The groups of one user's sequences (`seqs`, any order), at most `days` of them, each a
    /// list of sequence ids; fewer than `days` when the user has too few.
    pub fn of(self, seqs: &[&SequenceFacts], days: usize, per_day: usize) -> Vec<Vec<String>> {
        let mut seqs: Vec<&SequenceFacts> = seqs.to_vec();
        seqs.sort_by(|a, b| a.id.cmp(&b.id));
        match self {
            DayGroups::Consecutive => seqs
                .chunks(per_day.max(1))
                .filter(|c| c.len() == per_day)
                .take(days)
                .map(|c| c.iter().map(|s| s.id.clone()).collect())
                .collect(),
            DayGroups::StairPairs => {
                let up = seqs.iter().filter(|s| s.holds("SA"));
                let down: Vec<_> = seqs.iter().filter(|s| s.holds("SD")).collect();
                up.zip(down)
                    .filter(|(a, d)| a.id != d.id && (a.holds("LG") || d.holds("LG")))
                    .take(days)
                    .map(|(a, d)| vec![a.id.clone(), d.id.clone()])
                    .collect()
            }
        }
    }
}

/// The self-labelling days protocol (paper Sec. V-C).
#[derive(Debug, Clone, PartialEq)]
pub struct DaysProtocol {
    /// Days simulated (day 0 is the model trained without the new user).
    pub days: usize,
    /// How each new user's sequences form the days' groups.
    pub groups: DayGroups,
    /// The new users are the test dataset's (`new-users-from: test-dataset`): day 0 trains on
    /// every user of the dataset, and each user of the test dataset is a new user in turn.
    pub new_users_from_test: bool,
    pub sequences_per_day: usize,
    /// Orderings of each new user's sequences, one run each (the paper: 6).
    pub orderings: usize,
    /// The new users; `None` takes every user with `days` groups.
    pub new_users: Option<Vec<String>>,
    pub arms: Vec<ArmKind>,
    /// Confidence threshold of the `thresholded` arm, in (0, 1].
    pub threshold: f64,
    pub delta: DeltaSource,
    pub update: Update,
}

impl DaysProtocol {
    /// Sequences a new user needs under the consecutive rule.
    pub fn sequences_needed(&self) -> usize {
        self.days * self.sequences_per_day
    }

    /// The day groups of `user` in `data` (sequence ids, at most `days` groups).
    pub fn groups_of(&self, data: &DatasetFacts, user: &str) -> Vec<Vec<String>> {
        self.groups
            .of(&data.sequences_of(user), self.days, self.sequences_per_day)
    }
}

/// The evaluation protocol.
#[derive(Debug, Clone, PartialEq)]
pub enum Protocol {
    CrossValidation,
    SelfLabellingDays(DaysProtocol),
}

/// Which test sequences keep their per-step predictions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SequenceSelection {
    All,
    None,
    /// The first test sequence (by id) of each test user.
    First,
}

impl SequenceSelection {
    pub fn name(self) -> &'static str {
        match self {
            SequenceSelection::All => "all",
            SequenceSelection::None => "none",
            SequenceSelection::First => "first",
        }
    }
}

/// Which predictions a run keeps (metrics are always kept).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StorePredictions {
    /// Target-window offsets, sorted; a model that does not estimate an offset (the Random
    /// Forest estimates only 0) stores the ones it has.
    pub offsets: Vec<i64>,
    pub sequences: SequenceSelection,
}

impl StorePredictions {
    /// Nothing stored.
    pub fn none() -> Self {
        Self {
            offsets: Vec::new(),
            sequences: SequenceSelection::None,
        }
    }
}

/// A model entry as written (before sweeps).
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    pub name: String,
    pub spec: ModelSpec,
}

/// What the runner knows about a dataset from its manifest.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct DatasetFacts {
    /// The manifest's content fingerprint; part of every run id.
    pub fingerprint: String,
    pub features: Vec<String>,
    pub users: Vec<String>,
    /// Samples in the shortest sequence.
    pub min_sequence_len: usize,
    pub sequences_per_user: BTreeMap<String, usize>,
    /// Every sequence with its labelled samples per class (the manifest's `class_samples`).
    pub sequences: Vec<SequenceFacts>,
}

impl DatasetFacts {
    /// The sequences of `user`.
    pub fn sequences_of(&self, user: &str) -> Vec<&SequenceFacts> {
        self.sequences.iter().filter(|s| s.user == user).collect()
    }
}

/// One sequence of a dataset, from its manifest.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct SequenceFacts {
    pub id: String,
    pub user: String,
    /// Labelled samples per class name (`SA`, `LG`, `SD`).
    pub class_samples: BTreeMap<String, usize>,
}

impl SequenceFacts {
    /// `n` sequences per user, named `<user>-s<i>` (i from 1, two digits) and holding samples of
    /// every class: the facts of a dataset described by its counts alone (hand-written facts).
    pub fn numbered(users: &[String], n: usize) -> Vec<SequenceFacts> {
        users
            .iter()
            .flat_map(|u| {
                (1..=n).map(move |i| SequenceFacts {
                    id: format!("{u}-s{i:02}"),
                    user: u.clone(),
                    class_samples: ["SA", "LG", "SD"]
                        .iter()
                        .map(|c| (c.to_string(), 100))
                        .collect(),
                })
            })
            .collect()
    }

    /// Whether the sequence holds samples labelled `class`.
    pub fn holds(&self, class: &str) -> bool {
        self.class_samples.get(class).is_some_and(|n| *n > 0)
    }
}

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

    /// Checks what needs the dataset: features, users, sequence counts and lengths.
    pub fn validate_against(&self, data: &DatasetFacts) -> Result<(), SpecError> {
        let mut p = Problems::default();
        self.check_facts(data, &mut p);
        p.finish(&self.source)
    }

    /// Checks the external test dataset (`test-dataset`) against its facts.
    pub fn validate_test_against(&self, test: &DatasetFacts) -> Result<(), SpecError> {
        let mut p = Problems::default();
        let at = FieldPath::root().key("test-dataset");
        for f in &self.dataset.features {
            if !test.features.contains(f) {
                p.push(
                    at.key("path"),
                    format!(
                        "feature `{f}` is not in the test dataset (it has: {})",
                        test.features.join(", ")
                    ),
                );
            }
        }
        if test.users.is_empty() {
            p.push(at.key("path"), "the test dataset has no users");
        }
        if let Protocol::SelfLabellingDays(d) = &self.protocol
            && d.new_users_from_test
        {
            self.check_new_users(d, test, &mut p);
        }
        p.finish(&self.source)
    }

    fn check_facts(&self, data: &DatasetFacts, p: &mut Problems) {
        let root = FieldPath::root();
        let users: BTreeSet<&str> = data.users.iter().map(String::as_str).collect();
        let n = users.len();
        for (i, f) in self.dataset.features.iter().enumerate() {
            if !data.features.contains(f) {
                p.push(
                    root.key("dataset").key("features").index(i),
                    format!(
                        "feature `{f}` is not in the dataset (it has: {})",
                        data.features.join(", ")
                    ),
                );
            }
        }
        if n < 2 {
            p.push(
                root.key("dataset").key("path"),
                format!("the dataset has {n} user(s); every protocol needs at least 2"),
            );
            return;
        }
        let target = 2 * self.window.target_half + 1;
        if target > data.min_sequence_len {
            p.push(
                root.key("window").key("target-half"),
                format!(
                    "the target window (2N+1 = {target} samples) is longer than the shortest sequence ({} samples)",
                    data.min_sequence_len
                ),
            );
        }
        if self.window.edge == Edge::FullWindow {
            for v in &self.variants {
                let m = v.spec.input_window();
                if m > data.min_sequence_len {
                    p.push(
                        root.key("models").key(&v.model),
                        format!(
                            "the input window ({m} samples{}) is longer than the shortest sequence ({} samples); use window.edge: pad-start or a smaller window",
                            sweep_note(v),
                            data.min_sequence_len
                        ),
                    );
                }
            }
        }
        // The smallest number of training users any run of this protocol has.
        let smallest_train = match (&self.protocol, &self.folds) {
            (Protocol::SelfLabellingDays(_), _) | (_, Folds::LeaveOneUserOut) => n - 1,
            (_, Folds::LeaveOneUserOutSubset { test_users }) => {
                let at = root
                    .key("folds")
                    .key("leave-one-user-out-subset")
                    .key("test-users");
                for (i, u) in test_users.iter().enumerate() {
                    if !users.contains(u.as_str()) {
                        p.push(at.index(i), format!("user `{u}` is not in the dataset"));
                    }
                }
                n - 1
            }
            (_, Folds::KFold { k, .. }) => {
                let at = root.key("folds").key("k-fold").key("k");
                if *k > n {
                    p.push(
                        at,
                        format!("k = {k} is more than the {n} users of the dataset"),
                    );
                    // Not a second problem about the same cause.
                    n - 1
                } else {
                    n - n.div_ceil(*k)
                }
            }
            (_, Folds::Explicit { train, test }) => {
                let at = root.key("folds").key("explicit");
                for (side, list) in [("train", train), ("test", test)] {
                    for (i, u) in list.iter().enumerate() {
                        if !users.contains(u.as_str()) {
                            p.push(
                                at.key(side).index(i),
                                format!("user `{u}` is not in the dataset"),
                            );
                        }
                    }
                }
                train.len()
            }
        };
        for v in &self.variants {
            if let Some(t) = v.spec.training()
                && let crate::model::Validation::Users(n) = t.validation
                && n >= smallest_train
            {
                p.push(
                    root.key("models").key(&v.model).key("validation"),
                    format!(
                        "validation users = {n} leaves no user to train on: the smallest training set has {smallest_train} users{}",
                        sweep_note(v)
                    ),
                );
            }
        }
        if let Protocol::SelfLabellingDays(d) = &self.protocol
            && !d.new_users_from_test
        {
            self.check_new_users(d, data, p);
        }
    }

    /// The new users of the days protocol against the facts of the dataset they come from.
    fn check_new_users(&self, d: &DaysProtocol, data: &DatasetFacts, p: &mut Problems) {
        let users: BTreeSet<&str> = data.users.iter().map(String::as_str).collect();
        let at = FieldPath::root().key("protocol").key("self-labelling-days");
        let groups = |u: &str| d.groups_of(data, u).len();
        let lacks = |u: &str| match d.groups {
            DayGroups::Consecutive => format!(
                "user `{u}` has {} sequences; {} days × {} per day need {}",
                data.sequences_per_user.get(u).copied().unwrap_or(0),
                d.days,
                d.sequences_per_day,
                d.sequences_needed()
            ),
            DayGroups::StairPairs => format!(
                "user `{u}` has {} stair pairs (a stair-ascent and a stair-descent recording holding level walking between them); {} days need {}",
                groups(u),
                d.days,
                d.days
            ),
        };
        match &d.new_users {
            Some(list) => {
                for (i, u) in list.iter().enumerate() {
                    let path = at.key("new-users").index(i);
                    if !users.contains(u.as_str()) {
                        p.push(path, format!("user `{u}` is not in the dataset"));
                    } else if groups(u) < d.days {
                        p.push(path, lacks(u));
                    }
                }
            }
            None => {
                if !users.iter().any(|u| groups(u) >= d.days) {
                    let message = match d.groups {
                        DayGroups::Consecutive => format!(
                            "no user has the {} sequences that {} days × {} per day need (the most is {})",
                            d.sequences_needed(),
                            d.days,
                            d.sequences_per_day,
                            users
                                .iter()
                                .map(|u| data.sequences_per_user.get(*u).copied().unwrap_or(0))
                                .max()
                                .unwrap_or(0)
                        ),
                        DayGroups::StairPairs => format!(
                            "no user has the {} stair pairs that {} days need (the most is {})",
                            d.days,
                            d.days,
                            users.iter().map(|u| groups(u)).max().unwrap_or(0)
                        ),
                    };
                    p.push(at.key("days"), message);
                }
            }
        }
    }

    /// The new users of the self-labelling protocol for `data`, sorted: the listed ones, or
    /// every user with enough sequences (users with fewer are not new users, though they still
    /// train the others' models).
    pub fn new_users(&self, data: &DatasetFacts) -> Vec<String> {
        let Protocol::SelfLabellingDays(d) = &self.protocol else {
            return Vec::new();
        };
        let mut out: Vec<String> = match &d.new_users {
            Some(list) => list.clone(),
            None => data
                .users
                .iter()
                .filter(|u| d.groups_of(data, u).len() >= d.days)
                .cloned()
                .collect(),
        };
        out.sort();
        out.dedup();
        out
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

fn validate(raw: RawSpec, source: SourceMap) -> Result<Spec, SpecError> {
    let mut p = Problems::default();
    let root = FieldPath::root();

    check::identifier(&mut p, &root.key("name"), "experiment name", &raw.name);

    let ds = root.key("dataset");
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
    let dataset = DatasetRef {
        path: raw.dataset.path.clone(),
        features: raw.dataset.features.clone(),
    };

    let test_dataset = raw.test_dataset.as_ref().map(|t| {
        if t.path.trim().is_empty() {
            p.push(
                root.key("test-dataset").key("path"),
                "test-dataset path must not be empty",
            );
        }
        TestDatasetRef {
            path: t.path.clone(),
        }
    });

    let w = root.key("window");
    let target_half = check::at_least(
        &mut p,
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
    let window = Window {
        target_half,
        edge: match raw.window.edge {
            RawEdge::FullWindow => Edge::FullWindow,
            RawEdge::PadStart => Edge::PadStart,
        },
    };
    let n = target_half as i64;

    let folds = check_folds(raw.folds.as_ref(), raw.test_dataset.is_some(), &mut p);

    if raw.seeds.is_empty() {
        p.push(root.key("seeds"), "seeds must list at least one seed");
    }
    if let Some((i, s)) = check::first_duplicate(&raw.seeds) {
        p.push(
            root.key("seeds").index(i),
            format!("seed {s} is listed twice"),
        );
    }

    // Models, then their sweep variants.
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
        check::identifier(&mut p, &at, "model name", name);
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
        sweep::expand(raw.sweep.as_ref(), &pairs, &mut p)
    } else {
        Vec::new()
    };

    let protocol = check_protocol(&raw, n, &variants, &mut p);
    let select = crate::select::check(raw.select.as_ref(), &raw.models, &models, &mut p);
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
    match (&protocol, &raw.test_dataset) {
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
    if let (Protocol::SelfLabellingDays(_), Some(f)) = (&protocol, &raw.folds)
        && !matches!(f, RawFolds::LeaveOneUserOut)
    {
        p.push(
            root.key("folds"),
            "self-labelling-days makes each new user the test user in turn: remove folds or use leave-one-user-out",
        );
    }

    let store = match &raw.store_predictions {
        None => StorePredictions::none(),
        Some(s) => {
            let at = root.key("store-predictions");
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
    };

    if !raw.compare.is_empty() && matches!(protocol, Protocol::SelfLabellingDays(_)) {
        p.push(
            root.key("compare"),
            "compare is for cross-validation: the self-labelling days are compared per arm and day",
        );
    }
    let compare = compare::check(&raw.compare, &models, n, &store, &mut p);
    let days_tests = match (&raw.days_tests, &protocol) {
        (None, _) => None,
        (Some(t), Protocol::SelfLabellingDays(d)) => Some(days_tests::check(t, d, &mut p)),
        (Some(_), Protocol::CrossValidation) => {
            p.push(
                root.key("days-tests"),
                "days-tests is for the self-labelling days: use compare for cross-validation",
            );
            None
        }
    };
    let mut resources = BTreeMap::new();
    for (model, r) in &raw.resources {
        let at = root.key("resources").key(model);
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
                cpus: count(&mut p, "cpus", r.cpus).map(|v| u32::try_from(v).unwrap_or(u32::MAX)),
                mem_mb: count(&mut p, "mem-mb", r.mem_mb),
                time_min: count(&mut p, "time-min", r.time_min),
            },
        );
    }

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
    })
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
