//! The dataset manifest, `data/<dataset>/manifest.yaml`.
//!
//! The manifest is the dataset's table of contents and its provenance: features with units, the
//! classes in order, the rate, where the data came from and with which settings, every sequence
//! with its user and per-class sample counts, every quality finding and what was done about it,
//! files that were rejected, and a content fingerprint of the canonical data.

use crate::error::DataError;
use crate::schema::{Class, Feature, Label, Sequence};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::path::Path;

/// Manifest format version; bump on an incompatible change.
pub const MANIFEST_FORMAT: u32 = 1;

/// File name of the manifest inside a dataset folder.
pub const MANIFEST_FILE: &str = "manifest.yaml";

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    pub format: u32,
    pub name: String,
    pub description: String,
    pub source: Source,
    pub rate_hz: f64,
    pub features: Vec<Feature>,
    /// Class names in model output order.
    pub classes: Vec<String>,
    /// How samples that are none of the classes are treated.
    pub label_rule: String,
    /// The source's activity codes, as stored in the `activity` column.
    pub activity_codes: BTreeMap<u16, String>,
    pub sequences: Vec<SequenceEntry>,
    /// Source files that could not be imported, with the reason.
    #[serde(default)]
    pub rejected: Vec<Rejected>,
    /// sha256 over the canonical content of every sequence (see [`fingerprint`]).
    pub fingerprint: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Source {
    /// `hugadb-v1`, `synthetic`, …
    pub kind: String,
    /// Where the raw data was read from, as given on the command line.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub citation: Option<String>,
    /// The importer's or generator's settings, so the import can be repeated exactly.
    pub settings: BTreeMap<String, String>,
    /// Marks data that must never stand in for real data in a reported result.
    #[serde(default)]
    pub synthetic: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SequenceEntry {
    pub id: String,
    pub user: String,
    pub condition: String,
    /// Parquet file relative to the dataset folder.
    pub file: String,
    pub samples: usize,
    pub duration_s: f64,
    /// Samples per class after resampling (keys are class names).
    pub class_samples: BTreeMap<String, usize>,
    pub excluded_samples: usize,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source_file: Option<String>,
    /// Raw samples per source activity code, before any resampling.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub raw_label_counts: BTreeMap<u16, usize>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub findings: Vec<Finding>,
}

/// A data-quality finding and the action taken.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Finding {
    /// Which sensor (`right_thigh`, `left_thigh`, …).
    pub sensor: String,
    /// Machine-readable kind, e.g. `gyro-amplified`.
    pub kind: String,
    /// Human-readable measurement behind the finding.
    pub detail: String,
    /// What the importer did: `accel-only-angle`, `excluded`, …
    pub action: String,
    /// How many raw samples the finding concerns, where it concerns a countable few (a run of
    /// unreadable cells, a dropped line); absent for whole-sensor findings.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub samples: Option<usize>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rejected {
    pub file: String,
    pub error: String,
}

impl Manifest {
    /// Reads and checks `dir/manifest.yaml`.
    pub fn read(dir: &Path) -> Result<Manifest, DataError> {
        let path = dir.join(MANIFEST_FILE);
        let text = std::fs::read_to_string(&path).map_err(|e| DataError::io(&path, e))?;
        let m: Manifest = serde_yaml::from_str(&text).map_err(|source| DataError::Yaml {
            path: path.clone(),
            source,
        })?;
        if m.format != MANIFEST_FORMAT {
            return Err(DataError::invalid(
                &path,
                format!(
                    "manifest format {} (this gaitcast reads {MANIFEST_FORMAT})",
                    m.format
                ),
            ));
        }
        if m.classes != Class::ALL.iter().map(|c| c.name()).collect::<Vec<_>>() {
            return Err(DataError::invalid(
                &path,
                format!("classes {:?}, expected [SA, LG, SD]", m.classes),
            ));
        }
        Ok(m)
    }

    /// Writes the manifest atomically (temporary file, then rename).
    pub fn write(&self, dir: &Path) -> Result<(), DataError> {
        let path = dir.join(MANIFEST_FILE);
        let text = serde_yaml::to_string(self).map_err(|source| DataError::Yaml {
            path: path.clone(),
            source,
        })?;
        crate::store::write_atomic(&path, text.as_bytes())
    }

    /// Feature names in column order.
    pub fn feature_names(&self) -> Vec<String> {
        self.features.iter().map(|f| f.name.clone()).collect()
    }

    /// Distinct users, sorted.
    pub fn users(&self) -> Vec<String> {
        let mut u: Vec<String> = self.sequences.iter().map(|s| s.user.clone()).collect();
        u.sort();
        u.dedup();
        u
    }
}

impl SequenceEntry {
    /// The entry describing `seq`, stored at `file`.
    pub fn describe(seq: &Sequence, file: String) -> SequenceEntry {
        let (counts, excluded) = seq.class_counts();
        SequenceEntry {
            id: seq.id.clone(),
            user: seq.user.to_string(),
            condition: seq.condition.clone(),
            file,
            samples: seq.len(),
            duration_s: seq.duration_s(),
            class_samples: Class::ALL
                .iter()
                .map(|c| (c.name().to_string(), counts[c.index()]))
                .collect(),
            excluded_samples: excluded,
            source_file: None,
            raw_label_counts: BTreeMap::new(),
            findings: Vec::new(),
        }
    }
}

/// Content fingerprint of a dataset: sha256 over every sequence, in id order, of its id, user,
/// condition, rate, feature names, feature values (f32 bits), label codes and activity codes.
/// It depends on the data only, not on how Parquet happened to encode it.
pub fn fingerprint<'a>(sequences: impl IntoIterator<Item = &'a Sequence>) -> String {
    let mut seqs: Vec<&Sequence> = sequences.into_iter().collect();
    seqs.sort_by(|a, b| a.id.cmp(&b.id));
    let mut h = Sha256::new();
    for s in seqs {
        for text in [s.id.as_str(), s.user.as_str(), s.condition.as_str()] {
            h.update((text.len() as u64).to_le_bytes());
            h.update(text.as_bytes());
        }
        h.update(s.rate_hz.to_le_bytes());
        for (name, col) in s.feature_names.iter().zip(&s.columns) {
            h.update((name.len() as u64).to_le_bytes());
            h.update(name.as_bytes());
            for v in col {
                h.update(v.to_bits().to_le_bytes());
            }
        }
        h.update(
            s.labels
                .iter()
                .map(|l: &Label| l.code() as u8)
                .collect::<Vec<u8>>(),
        );
        for a in &s.activity {
            h.update(a.to_le_bytes());
        }
    }
    format!("sha256:{}", hex::encode(h.finalize()))
}
