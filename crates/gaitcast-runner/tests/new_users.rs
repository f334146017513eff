//! New users from a second dataset (`new-users-from: test-dataset`): a lab records a recruit in
//! the HuGaDB format, imports the recordings as a dataset of their own, and runs the days with
//! day 0 trained on all of the first dataset. On the real recordings: importing one user's files
//! as the second dataset and the other users' as the first gives exactly that user's days in the
//! one-dataset protocol (the same day groups, δ, labels, AUROC, to the last bit).

use std::path::{Path, PathBuf};

use gaitcast_data::hugadb::{ImportOptions, import_dir};
use gaitcast_registry::rows::{self, DayRow, PseudoLabelRow};
use gaitcast_runner::{Workspace, execute_pending, plan};

fn hugadb() -> PathBuf {
    std::env::var_os("GAITCAST_HUGADB")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(
                std::env::var_os("CARGO_MANIFEST_DIR")
                    .unwrap_or_else(|| env!("CARGO_MANIFEST_DIR").into()),
            )
            .join("../../../shared/datasets/hugadb-v1")
        })
}

/// Links the raw files of `users` (two-digit participant numbers) into `dir`.
fn raw_subset(dir: &Path, users: &[&str]) {
    std::fs::create_dir_all(dir).expect("mkdir");
    let src = hugadb();
    let entries = std::fs::read_dir(&src).unwrap_or_else(|e| {
        panic!(
            "HuGaDB v1 is needed at {} (or GAITCAST_HUGADB): {e}",
            src.display()
        )
    });
    for e in entries {
        let name = e.expect("entry").file_name().to_string_lossy().into_owned();
        if users
            .iter()
            .any(|u| name.starts_with(&format!("HuGaDB_v1_various_{u}_")))
        {
            std::os::unix::fs::symlink(src.join(&name), dir.join(&name)).expect("link");
        }
    }
}

fn import(ws: &Path, raw: &Path, folder: &str, name: &str) {
    let report = import_dir(
        raw,
        &ws.join("data").join(folder),
        name,
        &ImportOptions::default(),
        &mut |_, _, _| {},
    )
    .expect("imports");
    assert!(report.errors.is_empty(), "{:?}", report.errors.len());
}

const PROTOCOL: &str = "\
window: { target-half: 15 }
seeds: [0]
models:
  tcn: { arch: tcn, channels: [8, 8, 8], epochs: 1, batch: 4, crop: 128, max-steps-per-epoch: 3, validation: { share: 0.2 } }
protocol:
  self-labelling-days:
    days: 3
    groups: stair-pairs
    orderings: 2
    new-users: [p01]
    arms: [ground-truth, self-label]
    delta: day0-validation
    update: fine-tune
    fine-tune-epochs: 1
    fine-tune-lr: 1.0e-3
    fine-tune-keep: last
";

/// Every day row and pseudo-label cell of the experiment's runs, by (arm, ordering, day).
fn days_of(ws: &Workspace, spec: &Path) -> (Vec<DayRow>, Vec<PseudoLabelRow>) {
    let planned = plan(ws, spec).expect("plans");
    assert_eq!(planned.runs.len(), 4, "2 orderings × 2 arms");
    let summary = execute_pending(ws, &planned, 1, &|_| {}).expect("executes");
    assert_eq!((summary.done, summary.failed), (4, 0));
    let (mut days, mut labels) = (Vec::new(), Vec::new());
    for run in &planned.runs {
        let folder = ws.registry.join("runs").join(run.id.to_string());
        days.extend(
            rows::read_file::<DayRow>(&folder.join("days.parquet"))
                .expect("days")
                .into_iter()
                .map(|(_, r)| r),
        );
        labels.extend(
            rows::read_file::<PseudoLabelRow>(&folder.join("pseudo_labels.parquet"))
                .expect("pseudo labels")
                .into_iter()
                .map(|(_, r)| r),
        );
    }
    days.sort_by(|a, b| (&a.arm, a.ordering, a.day).cmp(&(&b.arm, b.ordering, b.day)));
    labels.sort_by(|a, b| {
        (&a.arm, a.ordering, a.day, &a.truth, &a.label)
            .cmp(&(&b.arm, b.ordering, b.day, &b.truth, &b.label))
    });
    (days, labels)
}

#[test]
fn a_new_user_from_a_second_dataset_has_the_days_of_the_one_dataset_protocol() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let raw = tmp.path().join("raw");
    raw_subset(&raw.join("all"), &["01", "04", "05"]);
    raw_subset(&raw.join("lab"), &["04", "05"]);
    raw_subset(&raw.join("recruit"), &["01"]);

    // One dataset: p01 is the new user in turn, the others train day 0.
    let one = tmp.path().join("one");
    import(&one, &raw.join("all"), "hugadb-v1", "hugadb-v1");
    std::fs::create_dir_all(one.join("experiments")).expect("mkdir");
    let one_spec = one.join("experiments/days.yaml");
    std::fs::write(
        &one_spec,
        format!(
            "name: days\ndataset: {{ path: data/hugadb-v1, features: [left_thigh_angle, right_thigh_angle] }}\n{PROTOCOL}"
        ),
    )
    .expect("spec");

    // Two datasets: the lab's users (the same name, so validation splits are drawn alike) and
    // the recruit's recordings.
    let two = tmp.path().join("two");
    import(&two, &raw.join("lab"), "hugadb-v1", "hugadb-v1");
    import(&two, &raw.join("recruit"), "recruits", "recruits");
    std::fs::create_dir_all(two.join("experiments")).expect("mkdir");
    let two_spec = two.join("experiments/days.yaml");
    std::fs::write(
        &two_spec,
        format!(
            "name: days\ndataset: {{ path: data/hugadb-v1, features: [left_thigh_angle, right_thigh_angle] }}\ntest-dataset: {{ path: data/recruits }}\n{}",
            PROTOCOL.replace(
                "    new-users: [p01]\n",
                "    new-users-from: test-dataset\n"
            )
        ),
    )
    .expect("spec");

    let (one_days, one_labels) = days_of(&Workspace::at(&one), &one_spec);
    let (two_days, two_labels) = days_of(&Workspace::at(&two), &two_spec);
    assert_eq!(one_days.len(), 12, "4 runs × 3 days");
    assert!(one_days.iter().all(|d| d.user == "p01"));
    assert!(
        one_days
            .iter()
            .filter(|d| d.arm == "self-label")
            .all(|d| d.delta.is_some())
    );
    assert_eq!(two_days, one_days, "the same days, to the last bit");
    assert_eq!(two_labels, one_labels);
    // The two protocols are not one computation: their runs are their own.
    let ids = |ws: &Path, spec: &Path| -> Vec<String> {
        plan(&Workspace::at(ws), spec)
            .expect("plans")
            .runs
            .iter()
            .map(|r| r.id.to_string())
            .collect()
    };
    let (a, b) = (ids(&one, &one_spec), ids(&two, &two_spec));
    assert!(a.iter().all(|id| !b.contains(id)));
}
