//! The live chain ([`gaitcast_data::live::ThighChain`]) against the causal import, on real
//! HuGaDB files: fed the raw rows one at a time, it gives the imported angle and velocity
//! columns sample for sample. Needs `../shared/datasets/hugadb-v1` (or `GAITCAST_HUGADB`).

use gaitcast_data::hugadb::{
    self, AMPLIFICATION, GYRO_LSB_PER_DPS, ImportOptions, LEFT_THIGH, RIGHT_THIGH, SOURCE_RATE_HZ,
};
use gaitcast_data::live::ThighChain;
use std::path::PathBuf;

fn hugadb_dir() -> PathBuf {
    match std::env::var_os("GAITCAST_HUGADB") {
        Some(p) => PathBuf::from(p),
        None => PathBuf::from(
            std::env::var_os("CARGO_MANIFEST_DIR")
                .unwrap_or_else(|| env!("CARGO_MANIFEST_DIR").into()),
        )
        .join("../../../shared/datasets/hugadb-v1"),
    }
}

/// Streams `file` through two live chains (left, right thigh) and compares every output with
/// the causal import's columns; returns the number of samples compared.
fn compare(file: &str) -> usize {
    let path = hugadb_dir().join(file);
    assert!(path.is_file(), "HuGaDB v1 is missing at {}", path.display());
    let raw = hugadb::parse_file(&path).expect("parses");
    let opts = ImportOptions::default();
    let converted = hugadb::convert(&raw, &opts).expect("converts");
    let seq = converted.sequence.expect("kept");
    assert!(
        converted
            .entry
            .findings
            .iter()
            .all(|f| f.action == "gyro-rescaled"),
        "{file}: a repair or an accelerometer-only leg is not what a stream computes: {:?}",
        converted.entry.findings
    );
    let scale = |sensor: &str| {
        let rescaled = converted
            .entry
            .findings
            .iter()
            .any(|f| f.sensor == sensor && f.action == "gyro-rescaled");
        1.0 / GYRO_LSB_PER_DPS / if rescaled { AMPLIFICATION } else { 1.0 }
    };
    let mut legs = [("left_thigh", LEFT_THIGH), ("right_thigh", RIGHT_THIGH)].map(|(s, base)| {
        (
            base,
            ThighChain::new(SOURCE_RATE_HZ, opts.rate_out, opts.alpha, scale(s)).expect("chain"),
        )
    });
    let mut out: Vec<[f64; 4]> = Vec::new();
    for row in &raw.rows {
        let [(lb, left), (rb, right)] = &mut legs;
        let l = left.push(
            f64::from(row[*lb]),
            f64::from(row[*lb + 2]),
            f64::from(row[*lb + 4]),
        );
        let r = right.push(
            f64::from(row[*rb]),
            f64::from(row[*rb + 2]),
            f64::from(row[*rb + 4]),
        );
        assert_eq!(
            l.is_some(),
            r.is_some(),
            "both legs reach an output together"
        );
        if let (Some((la, lv)), Some((ra, rv))) = (l, r) {
            out.push([la, ra, lv, rv]);
        }
    }
    assert_eq!(
        out.len(),
        seq.len(),
        "{file}: as many outputs as the import"
    );
    for (i, o) in out.iter().enumerate() {
        for (c, value) in o.iter().enumerate() {
            // The import stores f32: the stream's f64 rounded the same way is the same number.
            assert_eq!(
                *value as f32, seq.columns[c][i],
                "{file}: column {} sample {i}",
                seq.feature_names[c]
            );
        }
    }
    out.len()
}

#[test]
fn the_live_chain_is_the_causal_import_sample_for_sample() {
    // A file with clean thigh gyroscopes, and one whose gyroscope the import rescales.
    let clean = compare("HuGaDB_v1_various_01_05.txt");
    assert!(clean > 900, "{clean} samples compared");
    let mut rescaled = 0;
    for entry in std::fs::read_dir(hugadb_dir()).expect("dataset folder") {
        let name = entry
            .expect("entry")
            .file_name()
            .to_string_lossy()
            .to_string();
        if !name.starts_with("HuGaDB_v1_various_") {
            continue;
        }
        let raw = hugadb::parse_file(&hugadb_dir().join(&name)).expect("parses");
        let c = hugadb::convert(&raw, &ImportOptions::default()).expect("converts");
        let all_rescaled_or_clean = c.entry.findings.iter().all(|f| f.action == "gyro-rescaled");
        if all_rescaled_or_clean && !c.entry.findings.is_empty() {
            rescaled = compare(&name);
            break;
        }
    }
    assert!(
        rescaled > 0,
        "a file with a rescaled gyroscope was compared"
    );
}

#[test]
fn a_bad_setting_is_an_error_that_names_it() {
    let err = ThighChain::new(58.8, 30.0, 1.5, 0.06).expect_err("alpha > 1");
    assert!(err.to_string().contains("alpha 1.5"), "{err}");
    let err = ThighChain::new(30.0, 58.8, 0.98, 0.06).expect_err("upsampling");
    assert!(!err.to_string().is_empty());
}
