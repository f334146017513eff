//! Classes, labels, identities and the in-memory sequence.
//!
//! The class order is fixed by the paper: SA, LG, SD. A sample that belongs to none of them
//! (standing, or any other activity of the source) keeps its place in the sequence, so time stays
//! continuous for the models' inputs, but carries [`Label::Excluded`]: it is never a training
//! target and never scored.

use serde::{Deserialize, Serialize};
use std::fmt;

/// The three walking modes, in the paper's order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Class {
    /// Stair ascent.
    SA,
    /// Level ground.
    LG,
    /// Stair descent.
    SD,
}

impl Class {
    /// All classes in canonical order; the index of a class here is its model output index.
    pub const ALL: [Class; 3] = [Class::SA, Class::LG, Class::SD];

    /// Index of the class in [`Class::ALL`].
    pub fn index(self) -> usize {
        match self {
            Class::SA => 0,
            Class::LG => 1,
            Class::SD => 2,
        }
    }

    /// The class at `index` of [`Class::ALL`].
    pub fn from_index(index: usize) -> Option<Class> {
        Class::ALL.get(index).copied()
    }

    /// The short name used in files and reports.
    pub fn name(self) -> &'static str {
        match self {
            Class::SA => "SA",
            Class::LG => "LG",
            Class::SD => "SD",
        }
    }

    /// Parses a short name (`SA`, `LG`, `SD`).
    pub fn parse(name: &str) -> Option<Class> {
        Class::ALL.into_iter().find(|c| c.name() == name)
    }
}

impl fmt::Display for Class {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The label of one sample: a walking mode, or excluded from targets and scoring.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Label {
    Class(Class),
    Excluded,
}

impl Label {
    /// Wire code in Parquet: the class index, or −1 for excluded.
    pub fn code(self) -> i8 {
        match self {
            Label::Class(c) => c.index() as i8,
            Label::Excluded => -1,
        }
    }

    /// Inverse of [`Label::code`]; `None` for a code that means nothing.
    pub fn from_code(code: i8) -> Option<Label> {
        match code {
            -1 => Some(Label::Excluded),
            c if c >= 0 => Class::from_index(c as usize).map(Label::Class),
            _ => None,
        }
    }

    /// The class, if the sample is scored.
    pub fn class(self) -> Option<Class> {
        match self {
            Label::Class(c) => Some(c),
            Label::Excluded => None,
        }
    }
}

/// A participant's identity, checked when parsed: non-empty, ASCII letters, digits, `-` or `_`.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct UserId(String);

impl UserId {
    pub fn new(id: impl Into<String>) -> Result<Self, String> {
        let id = id.into();
        if id.is_empty()
            || !id
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
        {
            return Err(format!(
                "user id {id:?} must be non-empty ASCII letters, digits, '-' or '_'"
            ));
        }
        Ok(Self(id))
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl TryFrom<String> for UserId {
    type Error = String;
    fn try_from(value: String) -> Result<Self, Self::Error> {
        UserId::new(value)
    }
}

impl From<UserId> for String {
    fn from(value: UserId) -> Self {
        value.0
    }
}

impl fmt::Display for UserId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

/// A feature column: its name and unit.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Feature {
    pub name: String,
    pub unit: String,
}

impl Feature {
    pub fn new(name: &str, unit: &str) -> Self {
        Self {
            name: name.to_string(),
            unit: unit.to_string(),
        }
    }
}

/// The canonical features every importer and the generator produce, in this order.
pub fn thigh_features() -> Vec<Feature> {
    vec![
        Feature::new("left_thigh_angle", "deg"),
        Feature::new("right_thigh_angle", "deg"),
        Feature::new("left_thigh_velocity", "deg/s"),
        Feature::new("right_thigh_velocity", "deg/s"),
    ]
}

/// One continuous recording, in memory. Columns are feature-major: `columns[f][t]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Sequence {
    /// Unique within its dataset; also the Parquet file stem.
    pub id: String,
    pub user: UserId,
    /// Recording condition (for instance `exo-on`, `exo-off`, or the source's activity set).
    pub condition: String,
    pub rate_hz: f64,
    pub feature_names: Vec<String>,
    pub columns: Vec<Vec<f32>>,
    pub labels: Vec<Label>,
    /// The source's own activity code per sample (HuGaDB's ids; the generator's route segments).
    pub activity: Vec<u16>,
}

impl Sequence {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.labels.len()
    }

    pub fn is_empty(&self) -> bool {
        self.labels.is_empty()
    }

    /// Duration in seconds.
    pub fn duration_s(&self) -> f64 {
        self.len() as f64 / self.rate_hz
    }

    /// The column of the named feature.
    pub fn feature(&self, name: &str) -> Option<&[f32]> {
        self.feature_names
            .iter()
            .position(|n| n == name)
            .map(|i| self.columns[i].as_slice())
    }

    /// Samples per class, in [`Class::ALL`] order, and the excluded count.
    pub fn class_counts(&self) -> ([usize; 3], usize) {
        let mut counts = [0usize; 3];
        let mut excluded = 0;
        for l in &self.labels {
            match l {
                Label::Class(c) => counts[c.index()] += 1,
                Label::Excluded => excluded += 1,
            }
        }
        (counts, excluded)
    }

    /// Checks the internal shape: every column and the activity as long as the labels.
    pub fn check_shape(&self) -> Result<(), String> {
        if self.columns.len() != self.feature_names.len() {
            return Err(format!(
                "sequence {}: {} columns for {} feature names",
                self.id,
                self.columns.len(),
                self.feature_names.len()
            ));
        }
        for (name, col) in self.feature_names.iter().zip(&self.columns) {
            if col.len() != self.len() {
                return Err(format!(
                    "sequence {}: column {name} has {} samples, labels have {}",
                    self.id,
                    col.len(),
                    self.len()
                ));
            }
        }
        if self.activity.len() != self.len() {
            return Err(format!(
                "sequence {}: activity has {} samples, labels have {}",
                self.id,
                self.activity.len(),
                self.len()
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn label_codes_round_trip() {
        for l in [
            Label::Excluded,
            Label::Class(Class::SA),
            Label::Class(Class::LG),
            Label::Class(Class::SD),
        ] {
            assert_eq!(Label::from_code(l.code()), Some(l));
        }
        assert_eq!(Label::from_code(3), None);
        assert_eq!(Label::from_code(-2), None);
    }

    #[test]
    fn user_ids_are_checked() {
        assert!(UserId::new("p01").is_ok());
        assert!(UserId::new("").is_err());
        assert!(UserId::new("a/b").is_err());
    }
}
