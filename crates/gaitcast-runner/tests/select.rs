//! Recipe selection inside the training users (`select:`), end to end on real recordings (six
//! HuGaDB files of three participants): the outer test user's data never steers the choice.
//! The same experiment runs twice, the second time with that user's thigh signals changed:
//! every inner score and the choice are the same, while the outer score moves.

mod support;

use std::path::Path;

use gaitcast_data::hugadb::{LEFT_THIGH, RIGHT_THIGH};
use gaitcast_registry::{Registry, Value};
use gaitcast_runner::{Workspace, execute_pending, plan};

const SPEC: &str = "\
name: select
dataset: { path: data/hugadb-v1, features: [left_thigh_angle, right_thigh_angle] }
window: { target-half: 30 }
folds: { leave-one-user-out-subset: { test-users: [p01] } }
seeds: [0]
models:
  rf: { arch: random-forest, trees: 3 }
select:
  inner-folds: 2
  seed: 0
  candidates:
    rf: [ {}, { trees: 4, min-samples-leaf: 40 }, { min-samples-leaf: 1000000 } ]
";

/// Imports the files into `root`, the thigh signals of participant 01 shifted when `perturb`.
fn import(root: &Path, perturb: bool) {
    support::import_with(root, &support::FILES, &|f, text| {
        if !(perturb && f.contains("_01_")) {
            return text;
        }
        text.lines()
            .map(|line| {
                if line.starts_with('#') || line.trim().is_empty() {
                    return line.to_string();
                }
                let mut cells: Vec<String> = line.split('\t').map(str::to_string).collect();
                if let Ok(vals) = cells
                    .iter()
                    .map(|c| c.trim().parse::<i32>())
                    .collect::<Result<Vec<_>, _>>()
                {
                    for base in [LEFT_THIGH, RIGHT_THIGH] {
                        for c in [base, base + 2] {
                            cells[c] = (vals[c] + 900).clamp(-32768, 32767).to_string();
                        }
                        cells[base + 4] = (vals[base + 4] / 2).to_string();
                    }
                }
                cells.join("\t")
            })
            .collect::<Vec<_>>()
            .join("\n")
            + "\n"
    });
}

/// Runs the experiment in a fresh folder; its selection rows, the outer AUROC at k and the
/// report page.
fn run(perturb: bool) -> (Vec<Vec<Value>>, f64, String) {
    let dir = tempfile::tempdir().expect("temp dir");
    let ws = Workspace::at(dir.path());
    import(dir.path(), perturb);
    let spec = dir.path().join("experiments/select.yaml");
    std::fs::create_dir_all(spec.parent().expect("parent")).expect("mkdir");
    std::fs::write(&spec, SPEC).expect("writes the spec");
    let planned = plan(&ws, &spec).expect("plans");
    let summary = execute_pending(&ws, &planned, 1, &|_| {}).expect("executes");
    assert_eq!((summary.done, summary.failed), (1, 0));
    let reg = Registry::open_read_only(&ws.registry).expect("opens");
    let rows = reg
        .query(
            "SELECT candidate, inner_fold, \"user\", auroc, chosen FROM selection \
             ORDER BY candidate, inner_fold, \"user\"",
        )
        .expect("selection")
        .rows;
    let outer = reg
        .query(
            "SELECT value FROM metrics WHERE metric = 'auroc' AND class = 'macro' \
             AND \"offset\" = 0 AND \"user\" = 'p01'",
        )
        .expect("metrics")
        .rows[0][0]
        .as_f64()
        .expect("the outer AUROC");
    let data = gaitcast_analysis::report::gather(&ws.root, &reg, "select", &mut |w| panic!("{w}"))
        .expect("gathers");
    let html = gaitcast_report::render_experiment(&data).expect("renders");
    (rows, outer, html)
}

#[test]
fn selection_never_reads_the_outer_test_user() {
    let (rows, outer, html) = run(false);
    // 3 candidates × 2 inner folds × 1 inner test user each, never the outer test user.
    assert_eq!(rows.len(), 6);
    assert!(
        rows.iter().all(|r| r[2].as_str() != Some("p01")),
        "{rows:?}"
    );
    let chosen: Vec<i64> = rows
        .iter()
        .filter(|r| r[4] == Value::Bool(true))
        .filter_map(|r| r[0].as_i64())
        .collect();
    assert_eq!(chosen.len(), 2, "one candidate's rows are marked chosen");
    // The forest that cannot split scores chance and is never chosen.
    assert_ne!(chosen[0], 2);
    // The report shows the fold's choice: one chosen cell, under the chosen candidate.
    let table = &html[html
        .find("data-table=\"selection\"")
        .expect("selection table")..];
    let table = &table[..table.find("</table>").expect("table end")];
    assert_eq!(table.matches("data-chosen=\"true\"").count(), 1, "{table}");
    assert!(table.contains("data-user=\"p01\""));
    let (perturbed, perturbed_outer, _) = run(true);
    assert_eq!(
        perturbed, rows,
        "the inner scores and the choice do not see p01"
    );
    assert_ne!(
        outer, perturbed_outer,
        "the perturbation reaches the outer score"
    );
}
