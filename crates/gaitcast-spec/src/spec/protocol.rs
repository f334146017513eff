//! The evaluation protocol: cross-validation, or the self-labelling days with their arms, δ,
//! update rule and day groups.

use super::{DatasetFacts, SequenceFacts};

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
    /// runner looks up in the registry and passes to [`Spec::plan`](super::Spec::plan).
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
