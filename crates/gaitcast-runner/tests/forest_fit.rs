//! The fit check judges forests too: a forest that cannot split (its leaves must hold more
//! samples than it is given) predicts a constant and is flagged as not learned, with its
//! training-sequence AUROC and the reason; an ordinary forest is judged learned on the same data.
//! Real recordings (four HuGaDB files of two participants).

mod support;

use gaitcast_registry::Registry;
use gaitcast_runner::{Workspace, execute_pending, plan};

const SPEC: &str = "\
name: forest-fit
dataset: { path: data/hugadb-v1, features: [left_thigh_angle, right_thigh_angle] }
window: { target-half: 60 }
folds: { leave-one-user-out-subset: { test-users: [p01] } }
seeds: [0]
models:
  rf: { arch: random-forest, trees: 3 }
  stump: { arch: random-forest, trees: 3, min-samples-leaf: 1000000 }
";

#[test]
fn a_forest_that_cannot_split_is_flagged_and_an_ordinary_one_is_not() {
    let dir = tempfile::tempdir().expect("temp dir");
    let ws = Workspace::at(dir.path());
    support::import(dir.path(), &support::FILES[..4]);
    let spec = dir.path().join("experiments/forest-fit.yaml");
    std::fs::create_dir_all(spec.parent().expect("parent")).expect("mkdir");
    std::fs::write(&spec, SPEC).expect("writes the spec");
    let planned = plan(&ws, &spec).expect("plans");
    let summary = execute_pending(&ws, &planned, 1, &|_| {}).expect("executes");
    assert_eq!((summary.done, summary.failed), (2, 0));
    let reg = Registry::open_read_only(&ws.registry).expect("opens");
    let r = reg
        .query(
            "SELECT model, learned, val_auroc, reasons FROM experiment_fits \
             WHERE experiment = 'forest-fit' ORDER BY model",
        )
        .expect("fits");
    assert_eq!(r.rows.len(), 2);
    let (rf, stump) = (&r.rows[0], &r.rows[1]);
    assert_eq!(rf[0].as_str(), Some("rf"));
    assert_eq!(rf[1], gaitcast_registry::Value::Bool(true), "{rf:?}");
    assert!(rf[2].as_f64().is_some_and(|a| a >= 0.7), "{rf:?}");
    assert_eq!(stump[1], gaitcast_registry::Value::Bool(false), "{stump:?}");
    let reasons = stump[3].as_str().unwrap_or_default();
    assert!(reasons.contains("training-sequence AUROC"), "{reasons}");
}
