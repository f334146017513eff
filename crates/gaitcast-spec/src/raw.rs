//! The experiment file as written: serde structs with `deny_unknown_fields` and kebab-case keys.
//!
//! Nothing here is checked beyond types; [`crate::Spec`] is the validated form. Counts are read
//! as signed integers so that a negative value gets a plain "must be >= 1, got -1" message from
//! validation rather than a type error. Model entries stay YAML values here: their `arch`
//! selects the parameter struct (see [`crate::model`]).

use serde::Deserialize;
use serde_yaml::Value as Yaml;
use std::collections::BTreeMap;
use std::fmt;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub(crate) struct RawSpec {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub dataset: RawDataset,
    #[serde(default)]
    pub test_dataset: Option<RawTestDataset>,
    #[serde(default)]
    pub window: RawWindow,
    #[serde(default)]
    pub folds: Option<RawFolds>,
    pub seeds: Vec<u64>,
    pub models: serde_yaml::Mapping,
    #[serde(default)]
    pub sweep: Option<RawSweep>,
    #[serde(default)]
    pub protocol: Option<RawProtocol>,
    #[serde(default)]
    pub store_predictions: Option<RawStore>,
    #[serde(default)]
    pub compare: Vec<RawCompare>,
    #[serde(default)]
    pub days_tests: Option<crate::days_tests::RawDaysTests>,
    #[serde(default)]
    pub resources: BTreeMap<String, RawResources>,
    #[serde(default)]
    pub select: Option<crate::select::RawSelect>,
}

/// One entry of `resources:` (what a cluster task of a model asks for).
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub(crate) struct RawResources {
    #[serde(default)]
    pub cpus: Option<i64>,
    #[serde(default)]
    pub mem_mb: Option<i64>,
    #[serde(default)]
    pub time_min: Option<i64>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub(crate) struct RawDataset {
    pub path: String,
    pub features: Vec<String>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub(crate) struct RawTestDataset {
    pub path: String,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
pub(crate) struct RawWindow {
    pub target_half: i64,
    pub edge: RawEdge,
}

impl Default for RawWindow {
    fn default() -> Self {
        Self {
            target_half: 60,
            edge: RawEdge::FullWindow,
        }
    }
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(crate) enum RawEdge {
    FullWindow,
    PadStart,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub(crate) enum RawFolds {
    LeaveOneUserOut,
    KFold {
        k: i64,
        seed: u64,
    },
    Explicit {
        train: Vec<String>,
        test: Vec<String>,
    },
    #[serde(rename_all = "kebab-case")]
    LeaveOneUserOutSubset {
        test_users: Vec<String>,
    },
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub(crate) struct RawSweep {
    #[serde(default)]
    pub grid: BTreeMap<String, Vec<Yaml>>,
    #[serde(default)]
    pub random: Option<RawRandom>,
    #[serde(default)]
    pub halving: Option<RawHalving>,
}

/// `sweep.halving`: successive halving of the variants per outer fold.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub(crate) struct RawHalving {
    pub min_epochs: i64,
    #[serde(default = "default_eta")]
    pub eta: i64,
}

fn default_eta() -> i64 {
    2
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub(crate) struct RawRandom {
    pub count: i64,
    pub seed: u64,
    pub params: BTreeMap<String, RawDistribution>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub(crate) enum RawDistribution {
    /// `[low, high]`, sampled uniformly in log space.
    LogUniform(Vec<f64>),
    Uniform(Vec<f64>),
    /// `[low, high]`, both included.
    IntUniform(Vec<i64>),
    Choice(Vec<Yaml>),
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub(crate) enum RawProtocol {
    CrossValidation,
    SelfLabellingDays(RawDays),
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
pub(crate) struct RawDays {
    pub days: i64,
    pub groups: RawGroups,
    pub sequences_per_day: i64,
    pub orderings: i64,
    pub new_users: Option<Vec<String>>,
    pub arms: Vec<RawArm>,
    pub threshold: f64,
    pub delta: RawDelta,
    pub update: RawUpdate,
    pub fine_tune_epochs: i64,
    pub fine_tune_lr: f64,
    pub fine_tune_keep: RawKeep,
    pub new_users_from: RawNewUsersFrom,
}

impl Default for RawDays {
    fn default() -> Self {
        Self {
            days: 3,
            groups: RawGroups::Consecutive,
            sequences_per_day: 2,
            orderings: 6,
            new_users: None,
            arms: vec![RawArm::GroundTruth, RawArm::SelfLabel],
            threshold: 0.9,
            delta: RawDelta::Offset(-10),
            update: RawUpdate::Retrain,
            fine_tune_epochs: 5,
            fine_tune_lr: 1e-4,
            fine_tune_keep: RawKeep::BestValidation,
            new_users_from: RawNewUsersFrom::Dataset,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(crate) enum RawArm {
    GroundTruth,
    SelfLabel,
    SelfLabelWalking,
    Unlabelled,
    Thresholded,
}

/// Where the new users come from: `dataset` (leave-one-user-out) or `test-dataset`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(crate) enum RawNewUsersFrom {
    Dataset,
    TestDataset,
}

/// Which weights a fine-tune keeps: `best-validation` (early stopping, the start included) or
/// `last` (every epoch runs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(crate) enum RawKeep {
    BestValidation,
    Last,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(crate) enum RawGroups {
    Consecutive,
    StairPairs,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(crate) enum RawUpdate {
    Retrain,
    FineTune,
}

/// `delta: -10`, `delta: day0-validation` or `delta: { from-experiment: <name> }`.
#[derive(Debug, Clone)]
pub(crate) enum RawDelta {
    Offset(i64),
    Day0Validation,
    FromExperiment(String),
}

impl<'de> Deserialize<'de> for RawDelta {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = RawDelta;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(
                    "an offset such as -10, day0-validation, or { from-experiment: <name> }",
                )
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Self::Value, E> {
                match v {
                    "day0-validation" => Ok(RawDelta::Day0Validation),
                    other => Err(E::custom(format!(
                        "delta `{other}`: expected an offset such as -10, day0-validation, or {{ from-experiment: <name> }}"
                    ))),
                }
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Self::Value, E> {
                Ok(RawDelta::Offset(v))
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Self::Value, E> {
                i64::try_from(v)
                    .map(RawDelta::Offset)
                    .map_err(|_| E::custom("delta is out of range"))
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                mut map: A,
            ) -> Result<Self::Value, A::Error> {
                let mut name = None;
                while let Some(key) = map.next_key::<String>()? {
                    if key != "from-experiment" {
                        return Err(serde::de::Error::unknown_field(&key, &["from-experiment"]));
                    }
                    name = Some(map.next_value::<String>()?);
                }
                name.map(RawDelta::FromExperiment)
                    .ok_or_else(|| serde::de::Error::missing_field("from-experiment"))
            }
        }
        d.deserialize_any(V)
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
pub(crate) struct RawStore {
    pub offsets: Vec<i64>,
    pub sequences: RawSequences,
}

impl Default for RawStore {
    fn default() -> Self {
        Self {
            offsets: vec![0],
            sequences: RawSequences::All,
        }
    }
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(crate) enum RawSequences {
    All,
    None,
    First,
}

/// One entry of `compare:` (see [`crate::compare`]).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub(crate) struct RawCompare {
    pub model: String,
    pub against: String,
    pub alternative: RawAlternative,
    #[serde(default)]
    pub offset: i64,
    #[serde(default)]
    pub metric: RawMetric,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(crate) enum RawAlternative {
    Greater,
    Less,
    TwoSided,
}

#[derive(Debug, Clone, Copy, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(crate) enum RawMetric {
    #[default]
    Auroc,
    Accuracy,
}
