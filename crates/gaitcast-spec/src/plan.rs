//! Planning: a validated [`Spec`] and the dataset's facts become [`RunPlan`]s, each with a
//! content id.
//!
//! # What a run is
//!
//! - Cross-validation: one run per model variant × seed × fold. Folds are descriptors
//!   ([`FoldSpec`]); the runner turns them into users with the data crate's splits
//!   (leave-one-user-out: one fold per user of the dataset; leave-one-user-out-subset: those
//!   of its folds that hold out a listed user, the same descriptors and so the same runs;
//!   k-fold: `k` folds by index; explicit: one fold).
//! - Self-labelling days: one run per model variant × seed × new user × ordering × arm. The
//!   days are *inside* a run, because day `d`'s training set holds what day `d − 1`'s model
//!   labelled, so the days of one arm form a chain that cannot be split; the run stores one row
//!   of metrics per day. The paper's protocol (5 users × 6 orderings × 2 arms) is 60 runs per
//!   seed, 30 per arm. Ordering `i` is the `i`-th ordering of the user's sequences in the
//!   runner's fixed enumeration (for six sequences in three pairs, the 3! = 6 orders of the
//!   pairs); day `d` uses the `d`-th group of `sequences-per-day` sequences.
//!
//! # Resolved config and run id
//!
//! Each run's resolved config is a JSON object holding everything that changes what the run
//! computes, and nothing else: `format`, `dataset.features`, `test-dataset.fingerprint` (when
//! there is one), `window`, `model` (its name and every parameter, defaults filled in), `seed`,
//! `fold`, `protocol` (with the ordering and arm, and δ, the threshold or the fine-tune epochs
//! and learning rate only where the arm and update use them) and `store-predictions`. It leaves out the
//! experiment's name and description, comments, key order and formatting, and the dataset's
//! path (its content is in the fingerprint): two experiments that ask for the same computation
//! share its run.
//!
//! ```text
//! digest = sha256( "gaitcast-run\0"
//!                  ‖ len ‖ canonical JSON of the resolved config
//!                  ‖ len ‖ dataset fingerprint
//!                  ‖ len ‖ code version )          (len: u64, little-endian byte count)
//! RunId  = the first 16 hex digits of digest
//! ```
//!
//! The canonical JSON has object keys sorted at every level, no whitespace, and serde_json's
//! shortest round-trip form for numbers. 64 bits of id make a collision among a project's
//! runs (10⁵ of them: p ≈ 3·10⁻¹⁰) negligible. Bump [`SPEC_FORMAT`] when the meaning of a
//! resolved field changes, so that old ids are not reused for different work.

use crate::error::{Problems, SpecError};
use crate::model::ModelSpec;
use crate::path::FieldPath;
use crate::spec::{
    ArmKind, DatasetFacts, DatasetRef, DayGroups, DeltaSource, Folds, Protocol, Spec,
    StorePredictions, TestDatasetRef, Update, Window, sweep_note,
};
use serde_json::{Map, Value as Json, json};
use sha2::{Digest, Sha256};
use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::str::FromStr;

/// Version of the resolved-config format; part of every run id.
pub const SPEC_FORMAT: u32 = 1;

/// Hex digits of a [`RunId`].
pub const RUN_ID_LEN: usize = 16;

/// A run's content id: 16 lowercase hex digits (see the module docs).
#[derive(Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct RunId(String);

impl RunId {
    /// The id of a resolved config on a dataset with a code version.
    pub fn compute(config: &Json, dataset_fingerprint: &str, code_version: &str) -> RunId {
        let mut h = Sha256::new();
        h.update(b"gaitcast-run\0");
        for part in [
            canonical_string(config).as_bytes(),
            dataset_fingerprint.as_bytes(),
            code_version.as_bytes(),
        ] {
            h.update((part.len() as u64).to_le_bytes());
            h.update(part);
        }
        let hex = hex::encode(h.finalize());
        RunId(hex[..RUN_ID_LEN].to_string())
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl fmt::Display for RunId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl fmt::Debug for RunId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "RunId({})", self.0)
    }
}

/// A run id that is not 16 lowercase hex digits.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("a run id is {RUN_ID_LEN} lowercase hex digits, got {0:?}")]
pub struct BadRunId(pub String);

impl FromStr for RunId {
    type Err = BadRunId;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s.len() == RUN_ID_LEN && s.bytes().all(|b| matches!(b, b'0'..=b'9' | b'a'..=b'f')) {
            Ok(RunId(s.to_string()))
        } else {
            Err(BadRunId(s.to_string()))
        }
    }
}

/// Which users a run trains and tests on, as a descriptor.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FoldSpec {
    /// `test_user` is tested (or is the new user of the days protocol); all others train.
    LeaveOneUserOut { test_user: String },
    /// Fold `index` of `k` over the users shuffled with `seed`.
    KFold { k: usize, seed: u64, index: usize },
    Explicit {
        train: Vec<String>,
        test: Vec<String>,
    },
}

impl FoldSpec {
    fn to_json(&self) -> Json {
        match self {
            FoldSpec::LeaveOneUserOut { test_user } => {
                json!({"leave-one-user-out": {"test-user": test_user}})
            }
            FoldSpec::KFold { k, seed, index } => {
                json!({"k-fold": {"k": k, "seed": seed, "index": index}})
            }
            FoldSpec::Explicit { train, test } => {
                json!({"explicit": {"train": train, "test": test}})
            }
        }
    }
}

/// The offset δ a self-labelling arm labels at: fixed when planned, or chosen inside the run
/// by the day-0 model on its validation sequences of the training users
/// ([`DeltaSource::Day0Validation`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DeltaRule {
    Offset(i64),
    Day0Validation,
}

impl DeltaRule {
    /// The value in run configs and day keys: the offset, or `"day0-validation"`.
    pub fn to_json(self) -> Json {
        match self {
            DeltaRule::Offset(o) => json!(o),
            DeltaRule::Day0Validation => json!("day0-validation"),
        }
    }
}

/// One arm of one self-labelling run, with the values it uses. Its name is [`Arm::kind`], an
/// [`ArmKind`]: the one arm vocabulary, which `run.json` and the registry store as well.
#[derive(Debug, Clone, PartialEq)]
pub enum Arm {
    GroundTruth,
    SelfLabel {
        delta: DeltaRule,
    },
    /// Self-labels only on the samples with a walking label (the ground-truth arm's samples).
    SelfLabelWalking {
        delta: DeltaRule,
    },
    /// Control: the day's sequences added without any label.
    Unlabelled,
    Thresholded {
        delta: DeltaRule,
        threshold: f64,
    },
}

impl Arm {
    /// The arm without its values.
    pub fn kind(&self) -> ArmKind {
        match self {
            Arm::GroundTruth => ArmKind::GroundTruth,
            Arm::SelfLabel { .. } => ArmKind::SelfLabel,
            Arm::SelfLabelWalking { .. } => ArmKind::SelfLabelWalking,
            Arm::Unlabelled => ArmKind::Unlabelled,
            Arm::Thresholded { .. } => ArmKind::Thresholded,
        }
    }

    /// The δ rule of an arm that labels with a model.
    pub fn delta(&self) -> Option<DeltaRule> {
        match self {
            Arm::GroundTruth | Arm::Unlabelled => None,
            Arm::SelfLabel { delta }
            | Arm::SelfLabelWalking { delta }
            | Arm::Thresholded { delta, .. } => Some(*delta),
        }
    }
}

/// The protocol part of one run.
#[derive(Debug, Clone, PartialEq)]
pub enum RunProtocol {
    CrossValidation,
    SelfLabellingDays {
        days: usize,
        sequences_per_day: usize,
        /// The rule that formed `groups`.
        grouping: DayGroups,
        /// The new user is a user of the test dataset, and day 0 trains on every user of the
        /// dataset (`new-users-from: test-dataset`).
        external: bool,
        /// The new user's `days` groups of sequence ids, in the rule's order; ordering `i` takes
        /// them in the `i`-th permutation. Part of the run's identity: a run is keyed by the
        /// sequences it tests and adds.
        groups: Vec<Vec<String>>,
        /// Which ordering of the new user's sequences, in `0..orderings`.
        ordering: usize,
        arm: Arm,
        update: Update,
    },
}

impl RunProtocol {
    fn to_json(&self) -> Json {
        match self {
            RunProtocol::CrossValidation => json!("cross-validation"),
            RunProtocol::SelfLabellingDays {
                days,
                sequences_per_day,
                grouping,
                external,
                groups,
                ordering,
                arm,
                update,
            } => {
                let mut m = Map::new();
                if *external {
                    m.insert("new-users-from".into(), json!("test-dataset"));
                }
                m.insert("days".into(), json!(days));
                m.insert("sequences-per-day".into(), json!(sequences_per_day));
                m.insert("grouping".into(), json!(grouping.name()));
                m.insert("groups".into(), json!(groups));
                m.insert("ordering".into(), json!(ordering));
                m.insert("arm".into(), json!(arm.kind().name()));
                // Early stopping validates on a split of the other users, drawn once and kept on
                // every day (the new user's data always trains).
                m.insert("validation-from".into(), json!("other-users-fixed"));
                if let Some(delta) = arm.delta() {
                    m.insert("delta".into(), delta.to_json());
                }
                if let Arm::Thresholded { threshold, .. } = arm {
                    m.insert("threshold".into(), json!(threshold));
                }
                m.insert(
                    "update".into(),
                    match update {
                        Update::Retrain => json!("retrain"),
                        // `keep: last` only where asked: earlier fine-tunes keep their ids.
                        Update::FineTune {
                            epochs,
                            lr,
                            keep_last: false,
                        } => json!({"fine-tune": {"epochs": epochs, "lr": lr}}),
                        Update::FineTune {
                            epochs,
                            lr,
                            keep_last: true,
                        } => json!({"fine-tune": {"epochs": epochs, "lr": lr, "keep": "last"}}),
                    },
                );
                json!({ "self-labelling-days": Json::Object(m) })
            }
        }
    }
}

/// What planning needs besides the spec.
#[derive(Debug, Clone, Copy)]
pub struct PlanContext<'a> {
    /// Facts of the training dataset (`dataset.path`), from its manifest.
    pub data: &'a DatasetFacts,
    /// Facts of `test-dataset`, when the spec has one.
    pub test_data: Option<&'a DatasetFacts>,
    /// The code version that runs will be computed with (e.g. the crate version and commit).
    pub code_version: &'a str,
    /// δ for a spec whose self-labelling δ is `{ from-experiment: … }`, as the runner found it.
    pub delta: Option<i64>,
}

impl<'a> PlanContext<'a> {
    pub fn new(data: &'a DatasetFacts, code_version: &'a str) -> Self {
        Self {
            data,
            test_data: None,
            code_version,
            delta: None,
        }
    }
}

/// One unit of work, self-contained for an executor.
#[derive(Debug, Clone, PartialEq)]
pub struct RunPlan {
    pub id: RunId,
    /// The experiment that planned it (a run may be shared by several; not part of the id).
    pub experiment: String,
    /// The model's name in `models`.
    pub model: String,
    /// Swept parameters and their values (`tcn.lr` → 0.001); empty when not swept.
    pub sweep: BTreeMap<String, Json>,
    pub spec: ModelSpec,
    pub seed: u64,
    pub fold: FoldSpec,
    pub protocol: RunProtocol,
    pub window: Window,
    pub dataset: DatasetRef,
    pub test_dataset: Option<TestDatasetRef>,
    pub store: StorePredictions,
    /// The recipe selection inside the training users, when the spec's `select:` names the
    /// model: then `spec` is the model as written and the run trains the chosen candidate.
    pub select: Option<crate::select::Selection>,
    /// The resolved config (keys sorted), hashed into `id`.
    pub config: Json,
}

impl RunPlan {
    /// The resolved config in its canonical text form (what is hashed).
    pub fn config_text(&self) -> String {
        canonical_string(&self.config)
    }
}

impl Spec {
    /// Expands the spec into its runs on a dataset, after checking it against the dataset's
    /// facts. Planning the same spec on the same data and code twice gives the same runs in
    /// the same order, with the same ids.
    pub fn plan(&self, ctx: &PlanContext<'_>) -> Result<Vec<RunPlan>, SpecError> {
        self.validate_against(ctx.data)?;
        let root = FieldPath::root();
        let mut p = Problems::default();
        let test_fingerprint = match (&self.test_dataset(), ctx.test_data) {
            (None, _) => None,
            (Some(_), None) => {
                p.push(
                    root.key("test-dataset"),
                    "planning needs the test dataset's facts (PlanContext::test_data)",
                );
                None
            }
            (Some(_), Some(t)) => {
                self.validate_test_against(t)?;
                Some(t.fingerprint.clone())
            }
        };
        let delta = self.resolve_delta(ctx.delta, &mut p);
        p.finish(self.source())?;

        let users: Vec<String> = ctx
            .data
            .users
            .iter()
            .cloned()
            .collect::<BTreeSet<_>>()
            .into_iter()
            .collect();
        let mut plans: Vec<RunPlan> = Vec::new();
        let mut ids = BTreeSet::new();
        for v in self.variants() {
            for &seed in self.seeds() {
                for (fold, protocol) in self.units(&users, ctx, delta) {
                    let select = self.selection(&v.model).cloned();
                    let mut config = self.resolved(
                        &v.model,
                        &v.spec,
                        seed,
                        &fold,
                        &protocol,
                        test_fingerprint.as_deref(),
                    );
                    if let (Some(s), Json::Object(m)) = (&select, &mut config) {
                        m.insert("select".into(), s.to_json());
                        config = canonicalize(config);
                    }
                    let id = RunId::compute(&config, &ctx.data.fingerprint, ctx.code_version);
                    if !ids.insert(id.clone()) {
                        continue;
                    }
                    plans.push(RunPlan {
                        id,
                        experiment: self.name().to_string(),
                        model: v.model.clone(),
                        sweep: v.sweep.clone(),
                        spec: v.spec.clone(),
                        seed,
                        fold,
                        protocol,
                        window: self.window(),
                        dataset: self.dataset().clone(),
                        test_dataset: self.test_dataset().cloned(),
                        store: self.store_predictions().clone(),
                        select,
                        config,
                    });
                }
            }
        }
        Ok(plans)
    }

    /// δ as the runs use it, checked against the window and the models.
    fn resolve_delta(&self, given: Option<i64>, p: &mut Problems) -> Option<i64> {
        let Protocol::SelfLabellingDays(d) = self.protocol() else {
            return None;
        };
        let at = FieldPath::root()
            .key("protocol")
            .key("self-labelling-days")
            .key("delta");
        match &d.delta {
            DeltaSource::Offset(o) => Some(*o),
            DeltaSource::Day0Validation => None,
            DeltaSource::FromExperiment(name) => {
                let Some(o) = given else {
                    p.push(
                        at,
                        format!(
                            "delta comes from experiment `{name}`: planning needs its value (PlanContext::delta)"
                        ),
                    );
                    return None;
                };
                let n = self.window().target_half as i64;
                if o < -n || o > n {
                    p.push(
                        at.clone(),
                        format!(
                            "delta from experiment `{name}` is {o}, outside the target window [-{n}, {n}]"
                        ),
                    );
                }
                if o != 0 && d.arms.iter().any(|a| a.uses_delta()) {
                    for v in self.variants() {
                        if !v.spec.estimates_target_window() {
                            p.push(
                                FieldPath::root().key("models").key(&v.model),
                                format!(
                                    "random-forest estimates only the current step (offset 0), so it cannot self-label at delta = {o} (from experiment `{name}`{})",
                                    sweep_note(v)
                                ),
                            );
                        }
                    }
                }
                Some(o)
            }
        }
    }

    /// The (fold, protocol) units of one model variant and seed.
    fn units(
        &self,
        users: &[String],
        ctx: &PlanContext<'_>,
        delta: Option<i64>,
    ) -> Vec<(FoldSpec, RunProtocol)> {
        match self.protocol() {
            Protocol::CrossValidation => {
                let folds: Vec<FoldSpec> = match self.folds() {
                    Folds::LeaveOneUserOut => users
                        .iter()
                        .map(|u| FoldSpec::LeaveOneUserOut {
                            test_user: u.clone(),
                        })
                        .collect(),
                    // The dataset's order, so that a subset plans its runs as the full
                    // leave-one-user-out does.
                    Folds::LeaveOneUserOutSubset { test_users } => users
                        .iter()
                        .filter(|u| test_users.contains(*u))
                        .map(|u| FoldSpec::LeaveOneUserOut {
                            test_user: u.clone(),
                        })
                        .collect(),
                    Folds::KFold { k, seed } => (0..*k)
                        .map(|index| FoldSpec::KFold {
                            k: *k,
                            seed: *seed,
                            index,
                        })
                        .collect(),
                    Folds::Explicit { train, test } => vec![FoldSpec::Explicit {
                        train: train.clone(),
                        test: test.clone(),
                    }],
                };
                folds
                    .into_iter()
                    .map(|f| (f, RunProtocol::CrossValidation))
                    .collect()
            }
            Protocol::SelfLabellingDays(d) => {
                let delta = match d.delta {
                    DeltaSource::Day0Validation => DeltaRule::Day0Validation,
                    _ => DeltaRule::Offset(delta.unwrap_or(0)),
                };
                // The new users' dataset: the test dataset's facts were checked to be there.
                let data = match (d.new_users_from_test, ctx.test_data) {
                    (true, Some(t)) => t,
                    _ => ctx.data,
                };
                let mut out = Vec::new();
                for user in self.new_users(data) {
                    let groups = d.groups_of(data, &user);
                    for ordering in 0..d.orderings {
                        for kind in &d.arms {
                            let arm = match kind {
                                ArmKind::GroundTruth => Arm::GroundTruth,
                                ArmKind::SelfLabel => Arm::SelfLabel { delta },
                                ArmKind::SelfLabelWalking => Arm::SelfLabelWalking { delta },
                                ArmKind::Unlabelled => Arm::Unlabelled,
                                ArmKind::Thresholded => Arm::Thresholded {
                                    delta,
                                    threshold: d.threshold,
                                },
                            };
                            out.push((
                                FoldSpec::LeaveOneUserOut {
                                    test_user: user.clone(),
                                },
                                RunProtocol::SelfLabellingDays {
                                    days: d.days,
                                    sequences_per_day: d.sequences_per_day,
                                    grouping: d.groups,
                                    external: d.new_users_from_test,
                                    groups: groups.clone(),
                                    ordering,
                                    arm,
                                    update: d.update,
                                },
                            ));
                        }
                    }
                }
                out
            }
        }
    }

    /// The resolved config of one run (see the module docs for what is in it).
    fn resolved(
        &self,
        model: &str,
        spec: &ModelSpec,
        seed: u64,
        fold: &FoldSpec,
        protocol: &RunProtocol,
        test_fingerprint: Option<&str>,
    ) -> Json {
        let mut model_json = spec.to_json();
        if let Json::Object(m) = &mut model_json {
            m.insert("name".into(), json!(model));
        }
        let w = self.window();
        let store = self.store_predictions();
        let mut m = Map::new();
        m.insert("format".into(), json!(SPEC_FORMAT));
        m.insert(
            "dataset".into(),
            json!({"features": self.dataset().features}),
        );
        if let Some(fp) = test_fingerprint {
            m.insert("test-dataset".into(), json!({"fingerprint": fp}));
        }
        m.insert(
            "window".into(),
            json!({"target-half": w.target_half, "edge": w.edge.name()}),
        );
        m.insert("model".into(), model_json);
        m.insert("seed".into(), json!(seed));
        m.insert("fold".into(), fold.to_json());
        m.insert("protocol".into(), protocol.to_json());
        m.insert(
            "store-predictions".into(),
            json!({"offsets": store.offsets, "sequences": store.sequences.name()}),
        );
        canonicalize(Json::Object(m))
    }
}

/// `v` with the keys of every object inserted in sorted order, so that it iterates sorted
/// whether or not serde_json's `preserve_order` feature is on somewhere in the build.
pub fn canonicalize(v: Json) -> Json {
    match v {
        Json::Object(m) => {
            let sorted: BTreeMap<String, Json> =
                m.into_iter().map(|(k, v)| (k, canonicalize(v))).collect();
            Json::Object(sorted.into_iter().collect())
        }
        Json::Array(a) => Json::Array(a.into_iter().map(canonicalize).collect()),
        other => other,
    }
}

/// The canonical text of `v`: keys sorted at every level, no whitespace.
pub fn canonical_string(v: &Json) -> String {
    fn write(v: &Json, out: &mut String) {
        match v {
            Json::Object(m) => {
                let mut keys: Vec<&String> = m.keys().collect();
                keys.sort();
                out.push('{');
                for (i, k) in keys.into_iter().enumerate() {
                    if i > 0 {
                        out.push(',');
                    }
                    out.push_str(&Json::String(k.clone()).to_string());
                    out.push(':');
                    write(&m[k], out);
                }
                out.push('}');
            }
            Json::Array(a) => {
                out.push('[');
                for (i, x) in a.iter().enumerate() {
                    if i > 0 {
                        out.push(',');
                    }
                    write(x, out);
                }
                out.push(']');
            }
            other => out.push_str(&other.to_string()),
        }
    }
    let mut out = String::new();
    write(v, &mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn canonical_text_sorts_keys_at_every_level() {
        let v = json!({"b": 1, "a": {"d": [1, {"z": 0, "y": 0.5}], "c": "x"}});
        assert_eq!(
            canonical_string(&v),
            r#"{"a":{"c":"x","d":[1,{"y":0.5,"z":0}]},"b":1}"#
        );
    }

    #[test]
    fn run_id_is_16_hex_and_separates_its_parts() {
        let c = json!({"a": 1});
        let id = RunId::compute(&c, "fp", "v1");
        assert_eq!(id.as_str().len(), RUN_ID_LEN);
        assert_eq!(id.as_str().parse::<RunId>().as_ref(), Ok(&id));
        assert_ne!(id, RunId::compute(&c, "fp", "v2"));
        assert_ne!(id, RunId::compute(&c, "fpv", "1"));
        assert_ne!(id, RunId::compute(&json!({"a": 2}), "fp", "v1"));
        assert!("ABCDEF0123456789".parse::<RunId>().is_err());
        assert!("abc".parse::<RunId>().is_err());
    }

    #[test]
    fn run_id_is_pinned() {
        // The id scheme is a promise to the registry: a change here orphans every stored run.
        let id = RunId::compute(&json!({"b": [1, 2.5], "a": "x"}), "fingerprint", "0.1.0");
        let mut h = Sha256::new();
        h.update(b"gaitcast-run\0");
        for part in [&br#"{"a":"x","b":[1,2.5]}"#[..], b"fingerprint", b"0.1.0"] {
            h.update((part.len() as u64).to_le_bytes());
            h.update(part);
        }
        assert_eq!(id.as_str(), &hex::encode(h.finalize())[..16]);
        assert_eq!(id.as_str(), "db3f4771c99b1948");
    }
}
