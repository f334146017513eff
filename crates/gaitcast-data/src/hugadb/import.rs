//! Importing a folder of raw files into a dataset: every file parsed and converted, the ones
//! that fail reported and left out, the manifest written.

use super::{
    ACTIVITIES, Converted, ImportOptions, OtherActivityRule, UNREADABLE_ACTIVITY, convert,
    parse_file,
};
use crate::error::DataError;
use crate::manifest::{MANIFEST_FORMAT, Manifest, Rejected, Source};
use crate::schema::{Class, thigh_features};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The outcome of an import: the manifest written, and the errors of rejected files.
pub struct ImportReport {
    pub manifest: Manifest,
    pub errors: Vec<DataError>,
}

/// Imports every `HuGaDB_v1_*.txt` file of `src` into the dataset folder `out`, named `name`.
/// A file that fails is reported and skipped; every good file is written.
/// `progress` is called before each file with (index, total, path).
pub fn import_dir(
    src: &Path,
    out: &Path,
    name: &str,
    opts: &ImportOptions,
    progress: &mut dyn FnMut(usize, usize, &Path),
) -> Result<ImportReport, DataError> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(src)
        .map_err(|e| DataError::io(src, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .map(|n| n.to_string_lossy())
                .is_some_and(|n| n.starts_with("HuGaDB_v1_") && n.ends_with(".txt"))
        })
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(DataError::invalid(src, "no HuGaDB_v1_*.txt files here"));
    }
    let mut seqs = Vec::new();
    let mut entries = Vec::new();
    let mut rejected = Vec::new();
    let mut errors = Vec::new();
    for (i, path) in files.iter().enumerate() {
        progress(i, files.len(), path);
        match parse_file(path).and_then(|raw| convert(&raw, opts)) {
            Ok(Converted {
                sequence: Some(seq),
                entry,
            }) => {
                seqs.push(seq);
                entries.push(entry);
            }
            Ok(Converted {
                sequence: None,
                entry,
            }) => rejected.push(Rejected {
                file: entry.source_file.clone().unwrap_or_default(),
                error: format!(
                    "excluded by the gyroscope-defect policy: {}",
                    entry
                        .findings
                        .iter()
                        .map(|f| format!("{} {} ({})", f.sensor, f.kind, f.detail))
                        .collect::<Vec<_>>()
                        .join("; ")
                ),
            }),
            Err(e) => {
                rejected.push(Rejected {
                    file: path
                        .file_name()
                        .map(|n| n.to_string_lossy().to_string())
                        .unwrap_or_default(),
                    error: e.to_string(),
                });
                errors.push(e);
            }
        }
    }
    let mut activity_codes: BTreeMap<u16, String> = ACTIVITIES
        .iter()
        .map(|(k, v)| (*k, v.to_string()))
        .collect();
    // The placeholder code is named only where it occurs, so a clean import's manifest is the
    // one it always was.
    if entries
        .iter()
        .any(|e| e.raw_label_counts.contains_key(&UNREADABLE_ACTIVITY))
    {
        activity_codes.insert(UNREADABLE_ACTIVITY, "unreadable".to_string());
    }
    let manifest = Manifest {
        format: MANIFEST_FORMAT,
        name: name.to_string(),
        description: "HuGaDB v1 stair and level-walking recordings, thigh sagittal angles and rates".into(),
        source: Source {
            kind: "hugadb-v1".into(),
            path: Some(src.display().to_string()),
            citation: Some(
                "R. Chereshnev, A. Kertész-Farkas, HuGaDB: Human Gait Database for Activity Recognition from Wearable Inertial Sensor Networks, AIST 2017, doi:10.1007/978-3-319-73013-4_12".into(),
            ),
            settings: opts.settings(),
            synthetic: false,
        },
        rate_hz: opts.rate_out,
        features: thigh_features(),
        classes: Class::ALL.iter().map(|c| c.name().to_string()).collect(),
        label_rule: match opts.other_activity {
            OtherActivityRule::KeepUnscored => "walking=LG, going_up=SA, going_down=SD; every other activity kept in the sequence, labelled excluded (never a target, never scored)".into(),
            OtherActivityRule::Trim => "walking=LG, going_up=SA, going_down=SD; leading and trailing other activities cut; interior ones kept, labelled excluded".into(),
        },
        activity_codes,
        sequences: entries,
        rejected,
        fingerprint: String::new(),
    };
    let manifest = crate::store::write_dataset(out, manifest, &seqs)?;
    Ok(ImportReport { manifest, errors })
}
