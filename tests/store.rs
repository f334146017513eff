//! Parquet round trip of canonical sequences and the errors of damaged files.

use gaitcast_data::manifest::{MANIFEST_FORMAT, Manifest, Source};
use gaitcast_data::schema::thigh_features;
use gaitcast_data::store::{self, read_sequence, write_sequence};
use gaitcast_data::{Class, DataError, Dataset, Label, Sequence, UserId};

fn sample_sequence(id: &str, n: usize) -> Sequence {
    let labels: Vec<Label> = (0..n)
        .map(|i| match i % 7 {
            0 => Label::Excluded,
            1 | 2 => Label::Class(Class::SA),
            3 | 4 => Label::Class(Class::LG),
            _ => Label::Class(Class::SD),
        })
        .collect();
    Sequence {
        id: id.to_string(),
        user: UserId::new("u01").expect("valid id"),
        condition: "exo-on".into(),
        rate_hz: 30.0,
        feature_names: thigh_features().into_iter().map(|f| f.name).collect(),
        columns: (0..4)
            .map(|f| {
                (0..n)
                    .map(|i| ((i * (f + 3)) as f32 * 0.37).sin() * 40.0 + f32::EPSILON * i as f32)
                    .collect()
            })
            .collect(),
        labels,
        activity: (0..n).map(|i| (i % 5) as u16).collect(),
    }
}

#[test]
fn sequences_round_trip_exactly() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("s.parquet");
    let seq = sample_sequence("s1", 1234);
    write_sequence(&path, "test", &seq).expect("write");
    let back = read_sequence(&path).expect("read");
    assert_eq!(back, seq);
}

#[test]
fn datasets_round_trip_with_manifest_and_fingerprint() {
    let dir = tempfile::tempdir().expect("temp dir");
    let seqs = vec![sample_sequence("a", 300), sample_sequence("b", 200)];
    let manifest = Manifest {
        format: MANIFEST_FORMAT,
        name: "test".into(),
        description: "round trip".into(),
        source: Source {
            kind: "test".into(),
            path: None,
            citation: None,
            settings: Default::default(),
            synthetic: true,
        },
        rate_hz: 30.0,
        features: thigh_features(),
        classes: vec!["SA".into(), "LG".into(), "SD".into()],
        label_rule: "test".into(),
        activity_codes: Default::default(),
        sequences: vec![],
        rejected: vec![],
        fingerprint: String::new(),
    };
    let written = store::write_dataset(dir.path(), manifest, &seqs).expect("write dataset");
    let ds = Dataset::open(dir.path()).expect("open");
    assert_eq!(ds.manifest, written);
    assert_eq!(ds.load_all().expect("load"), seqs);
    ds.verify().expect("fingerprint");
    assert_eq!(
        ds.manifest.sequences[0].class_samples["SA"],
        seqs[0].class_counts().0[0]
    );

    // Changing one value changes the fingerprint, and verify notices.
    let mut other = seqs.clone();
    other[1].columns[2][17] += 0.001;
    store::write_sequence(&dir.path().join("sequences/b.parquet"), "test", &other[1])
        .expect("rewrite");
    let err = Dataset::open(dir.path())
        .expect("open")
        .verify()
        .expect_err("tampered data");
    assert!(err.to_string().contains("fingerprint"), "{err}");
}

#[test]
fn damaged_files_name_the_file() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("s.parquet");
    write_sequence(&path, "test", &sample_sequence("s1", 500)).expect("write");
    let bytes = std::fs::read(&path).expect("read");
    std::fs::write(&path, &bytes[..bytes.len() / 2]).expect("truncate");
    let err = read_sequence(&path).expect_err("truncated parquet");
    assert!(matches!(err, DataError::Parquet { .. }), "{err:?}");
    assert!(err.to_string().contains("s.parquet"), "{err}");

    let missing = Dataset::open(dir.path().join("nowhere")).expect_err("no manifest");
    assert!(missing.to_string().contains("manifest.yaml"), "{missing}");

    std::fs::write(
        dir.path().join("manifest.yaml"),
        "format: 1\nname: [unclosed\n",
    )
    .expect("write");
    let yaml = Dataset::open(dir.path()).expect_err("malformed manifest");
    assert!(yaml.to_string().contains("manifest.yaml"), "{yaml}");
}
