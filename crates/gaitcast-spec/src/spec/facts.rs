//! What a spec needs of the data: the facts the runner reads from a dataset manifest, and the
//! checks and choices of a spec against them (features, users, sequence counts and lengths,
//! the new users of the days).

use super::{DayGroups, DaysProtocol, Edge, Folds, Protocol, Spec, sweep_note};
use crate::error::{Problems, SpecError};
use crate::path::FieldPath;
use std::collections::{BTreeMap, BTreeSet};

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

impl Spec {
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
