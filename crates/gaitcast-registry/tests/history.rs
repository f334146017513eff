//! The experiments' append-only history: every distinct spec text the registry is given under a
//! name is kept with when it was first recorded; recording the same text again adds nothing,
//! recording another never rewrites an earlier version, a rebuild restores the table from the
//! files, and a torn last line is left out while any other bad line is an error naming it.

use gaitcast_registry::{Registry, RegistryLayout};

const V1: &str = "name: e\ncompare: []\n";
const V2: &str = "name: e\ncompare:\n  - { model: tcn, against: rf, alternative: greater }\n";

fn versions_sql(reg: &Registry) -> Vec<(i64, String)> {
    let r = reg
        .query("SELECT version, spec_sha256 FROM experiment_versions WHERE experiment = 'e' ORDER BY version")
        .expect("query");
    r.rows
        .iter()
        .map(|row| {
            (
                row[0].as_i64().expect("version"),
                row[1].as_str().expect("sha").to_owned(),
            )
        })
        .collect()
}

#[test]
fn a_spec_edited_after_its_first_version_is_a_new_version_and_never_overwrites_it() {
    let dir = tempfile::tempdir().expect("temp dir");
    let root = dir.path().join("registry");
    let mut reg = Registry::open(&root).expect("open");
    reg.add_experiment("e", "experiments/e.yaml", V1)
        .expect("v1");
    reg.add_experiment("e", "experiments/e.yaml", V1)
        .expect("v1 again");
    let one = reg.experiment_versions("e").expect("history");
    assert_eq!(one.len(), 1, "the same text is one version");
    assert_eq!(one[0].version, 1);
    assert_eq!(one[0].spec_yaml, V1);

    reg.add_experiment("e", "experiments/e.yaml", V2)
        .expect("v2");
    let two = reg.experiment_versions("e").expect("history");
    assert_eq!(two.len(), 2);
    assert_eq!(two[0], one[0], "the first version is kept as it was");
    assert_eq!((two[1].version, two[1].spec_yaml.as_str()), (2, V2));
    assert_ne!(two[0].spec_sha256, two[1].spec_sha256);
    // The current spec is the last one; the history keeps both.
    let current = reg.experiment("e").expect("read").expect("known");
    assert_eq!(current.spec_yaml.as_deref(), Some(V2));
    assert_eq!(versions_sql(&reg).len(), 2);

    // Going back to the first text is a third version, not a rewrite.
    reg.add_experiment("e", "experiments/e.yaml", V1)
        .expect("v1 once more");
    let three = reg.experiment_versions("e").expect("history");
    assert_eq!(three.len(), 3);
    assert_eq!(three[2].spec_sha256, three[0].spec_sha256);
    let before = versions_sql(&reg);
    drop(reg);

    // A rebuild restores the table from the history file.
    let (reg, _) = Registry::rebuild(&root).expect("rebuild");
    assert_eq!(versions_sql(&reg), before);
}

#[test]
fn a_torn_last_line_is_left_out_and_a_bad_line_is_named() {
    let dir = tempfile::tempdir().expect("temp dir");
    let root = dir.path().join("registry");
    let mut reg = Registry::open(&root).expect("open");
    reg.add_experiment("e", "experiments/e.yaml", V1)
        .expect("v1");
    let path = RegistryLayout::new(&root).experiment_history("e");
    let good = std::fs::read_to_string(&path).expect("history");
    std::fs::write(&path, format!("{good}{{\"experiment\": \"e\", \"vers")).expect("tear");
    assert_eq!(reg.experiment_versions("e").expect("torn tail").len(), 1);
    // The next version is appended after the torn tail is cut.
    reg.add_experiment("e", "experiments/e.yaml", V2)
        .expect("v2");
    assert_eq!(reg.experiment_versions("e").expect("history").len(), 2);
    std::fs::write(&path, format!("not json\n{good}")).expect("damage");
    let err = reg.experiment_versions("e").expect_err("a bad line");
    assert!(
        err.to_string()
            .contains("line 1 is not an experiment version"),
        "{err}"
    );
}
