//! Converting one parsed file into a canonical sequence and its manifest entry: names from the
//! file name, the repair, the gyroscope check and policy, the chain, the labels.

use super::chain::Chain;
use super::{
    ACTIVITY, AMPLIFICATION, GYRO_LSB_PER_DPS, GyroDefectPolicy, ImportOptions, LEFT_THIGH,
    OtherActivityRule, RIGHT_THIGH, RawFile, check_gyro, class_of, repair,
};
use crate::error::DataError;
use crate::manifest::{Finding, SequenceEntry};
use crate::schema::{Label, Sequence, UserId, thigh_features};
use crate::signal;
use std::path::Path;

/// `HuGaDB_v1_various_01_04.txt` → user `p01`, sequence `p01-04`, condition `various`.
pub fn names_from_file(path: &Path) -> Result<(UserId, String, String), DataError> {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    let parts: Vec<&str> = stem.split('_').collect();
    let bad = || {
        DataError::invalid(
            path,
            "file name is not HuGaDB_v1_<activity>_<participant>_<counter>.txt",
        )
    };
    if parts.len() != 5 || parts[0] != "HuGaDB" || parts[1] != "v1" {
        return Err(bad());
    }
    let participant: u32 = parts[3].parse().map_err(|_| bad())?;
    let counter: u32 = parts[4].parse().map_err(|_| bad())?;
    let user =
        UserId::new(format!("p{participant:02}")).map_err(|m| DataError::invalid(path, m))?;
    let id = format!("p{participant:02}-{}-{counter:02}", parts[2]);
    Ok((user, id, parts[2].to_string()))
}

/// One converted file: the sequence (or `None` when the defect policy excluded it), its manifest
/// entry with findings and raw counts.
pub struct Converted {
    pub sequence: Option<Sequence>,
    pub entry: SequenceEntry,
}

/// Converts a parsed file into a canonical sequence: its bad cells [`repair`]ed, then the
/// gyroscope check and the chosen [`Processing`](super::Processing) chain.
pub fn convert(raw: &RawFile, opts: &ImportOptions) -> Result<Converted, DataError> {
    let (user, id, condition) = names_from_file(&raw.path)?;
    let repaired = repair(raw, opts);
    let raw = &repaired.raw;
    let chain = Chain(opts);
    let mut findings = repaired.findings;
    let mut legs = Vec::new(); // (angle, velocity) at the output rate, left then right
    let mut excluded = false;
    for (sensor, base) in [("left_thigh", LEFT_THIGH), ("right_thigh", RIGHT_THIGH)] {
        let check = check_gyro(raw, base, opts.amplified_p99_lsb);
        let tilt = signal::tilt_deg(&raw.column(base + 2), &raw.column(base));
        let (angle, velocity) = if check.defective() {
            let action = match opts.gyro_defect {
                GyroDefectPolicy::AccelOnly => "accel-only-angle",
                GyroDefectPolicy::Rescale => "gyro-rescaled",
                GyroDefectPolicy::Exclude => {
                    excluded = true;
                    "file-excluded"
                }
            };
            findings.push(Finding {
                sensor: sensor.to_string(),
                kind: if check.amplified {
                    "gyro-amplified"
                } else {
                    "gyro-clipped"
                }
                .to_string(),
                detail: format!(
                    "p99 |gyro| = {:.0} LSB ({:.0} deg/s), {} samples at the int16 limit",
                    check.p99_abs_lsb,
                    check.p99_abs_lsb / GYRO_LSB_PER_DPS,
                    check.clipped_samples
                ),
                action: action.to_string(),
                samples: None,
            });
            if opts.gyro_defect == GyroDefectPolicy::Rescale && check.amplified {
                let gyro: Vec<f64> = raw
                    .column(base + 4)
                    .iter()
                    .map(|v| v / GYRO_LSB_PER_DPS / AMPLIFICATION)
                    .collect();
                let fused = signal::complementary(&tilt, &gyro, opts.rate_in, opts.alpha);
                (chain.resample(&fused)?, chain.resample(&gyro)?)
            } else {
                let angle = chain.resample(&chain.smooth(&tilt)?)?;
                let velocity = chain.derivative(&angle);
                (angle, velocity)
            }
        } else {
            let gyro: Vec<f64> = raw
                .column(base + 4)
                .iter()
                .map(|v| v / GYRO_LSB_PER_DPS)
                .collect();
            let fused = signal::complementary(&tilt, &gyro, opts.rate_in, opts.alpha);
            (chain.resample(&fused)?, chain.resample(&gyro)?)
        };
        legs.push((angle, velocity));
    }
    let idx = signal::nearest_indices(raw.rows.len(), opts.rate_in, opts.rate_out);
    let activity: Vec<u16> = idx.iter().map(|&i| raw.rows[i][ACTIVITY] as u16).collect();
    // An output sample is excluded when the raw sample its label comes from is (a long sensor
    // gap, an unreadable label).
    let labels: Vec<Label> = activity
        .iter()
        .zip(&idx)
        .map(|(&a, &i)| match class_of(a) {
            Some(c) if !repaired.excluded[i] => Label::Class(c),
            _ => Label::Excluded,
        })
        .collect();
    let (lo, hi) = match opts.other_activity {
        OtherActivityRule::KeepUnscored => (0, labels.len()),
        OtherActivityRule::Trim => {
            let lo = labels
                .iter()
                .position(|l| *l != Label::Excluded)
                .unwrap_or(0);
            let hi = labels
                .iter()
                .rposition(|l| *l != Label::Excluded)
                .map_or(lo, |p| p + 1);
            (lo, hi)
        }
    };
    let to_f32 = |v: &[f64]| v[lo..hi].iter().map(|&x| x as f32).collect::<Vec<f32>>();
    let seq = Sequence {
        id: id.clone(),
        user,
        condition,
        rate_hz: opts.rate_out,
        feature_names: thigh_features().into_iter().map(|f| f.name).collect(),
        columns: vec![
            to_f32(&legs[0].0),
            to_f32(&legs[1].0),
            to_f32(&legs[0].1),
            to_f32(&legs[1].1),
        ],
        labels: labels[lo..hi].to_vec(),
        activity: activity[lo..hi].to_vec(),
    };
    let file_name = raw
        .path
        .file_name()
        .map(|n| n.to_string_lossy().to_string());
    let mut entry = SequenceEntry::describe(&seq, format!("sequences/{id}.parquet"));
    entry.source_file = file_name;
    entry.raw_label_counts = raw.label_counts();
    entry.findings = findings;
    Ok(Converted {
        sequence: (!excluded).then_some(seq),
        entry,
    })
}
