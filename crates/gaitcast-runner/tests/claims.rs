//! Declarations against results, end to end on a tiny real registry (six HuGaDB recordings,
//! a two-fold TCN and forest): a comparison declared before its runs is `declared`; a compare
//! block edited after results makes the edited comparison `exploratory`; a recipe edited after
//! results leaves the declaration behind (`declared with another recipe`), and declaring again
//! then does not make it declared (the unchanged model's results came first); the committed
//! declaration file is append-only, and a fresh registry learns it from the file.

mod support;

use std::path::Path;

use gaitcast_registry::{ClaimStatus, Registry};
use gaitcast_runner::{Workspace, execute_pending, plan, runner::declare};

const SPEC: &str = "\
name: claims
dataset: { path: data/hugadb-v1, features: [left_thigh_angle, right_thigh_angle] }
window: { target-half: 60 }
folds: { leave-one-user-out-subset: { test-users: [p01, p02] } }
seeds: [0]
models:
  tcn: { arch: tcn, channels: [4, 4, 4], epochs: 1, batch: 4, crop: 128, max-steps-per-epoch: 2, validation: none }
  rf: { arch: random-forest, trees: 3 }
compare:
  - { model: tcn, against: rf, alternative: greater }
";

const CLAIM: &str = "compare tcn > rf auroc@0";

fn status(ws: &Workspace, claim: &str) -> ClaimStatus {
    let reg = Registry::open_read_only(&ws.registry).expect("opens");
    let all = reg.claim_status("claims").expect("claims");
    all.into_iter()
        .find(|s| s.claim == claim)
        .unwrap_or_else(|| panic!("no claim {claim:?}"))
}

/// Plans and executes the spec as it is now (records the experiment, runs what is pending).
fn run(ws: &Workspace, spec: &Path) {
    let planned = plan(ws, spec).expect("plans");
    let summary = execute_pending(ws, &planned, 2, &|_| {}).expect("executes");
    assert_eq!(summary.failed, 0);
}

#[test]
fn declarations_make_claims_declared_only_before_their_results() {
    let dir = tempfile::tempdir().expect("temp dir");
    let ws = Workspace::at(dir.path());
    support::import(dir.path(), &support::FILES[..4]);
    let spec = dir.path().join("experiments/claims.yaml");
    std::fs::create_dir_all(spec.parent().expect("parent")).expect("mkdir");
    std::fs::write(&spec, SPEC).expect("writes the spec");

    // Declared before anything ran.
    let (d, st) = declare(&ws, &spec, Some("first")).expect("declares");
    assert_eq!(d.number, 1);
    assert_eq!(st.len(), 1);
    assert_eq!(
        (st[0].status.as_str(), st[0].reason.as_str()),
        ("declared", "declared before any result")
    );
    let committed = dir.path().join("experiments/claims.declared.jsonl");
    assert!(committed.is_file(), "the committed file beside the spec");

    run(&ws, &spec);
    let s = status(&ws, CLAIM);
    assert!(s.is_declared(), "{s:?}");
    assert!(s.first_result.is_some() && s.declared_at.is_some());
    assert!(s.declared_at < s.first_result, "{s:?}");

    // The compare block edited after results: the edited comparison was never declared.
    std::fs::write(
        &spec,
        SPEC.replace("alternative: greater", "alternative: two-sided"),
    )
    .expect("edit");
    run(&ws, &spec);
    let edited = status(&ws, "compare tcn <> rf auroc@0");
    assert_eq!(
        (edited.status.as_str(), edited.reason.as_str()),
        ("exploratory", "never declared")
    );

    // The recipe edited after results: the declaration was of another recipe.
    let new_recipe = SPEC.replace("trees: 3", "trees: 4");
    std::fs::write(&spec, &new_recipe).expect("edit");
    run(&ws, &spec);
    let s = status(&ws, CLAIM);
    assert_eq!(
        (s.status.as_str(), s.reason.as_str()),
        ("exploratory", "declared with another recipe")
    );
    // Declaring it now comes after the TCN's results, which the claim still reads.
    let (d, st) = declare(&ws, &spec, None).expect("declares again");
    assert_eq!(d.number, 2);
    let s = st.iter().find(|s| s.claim == CLAIM).expect("the claim");
    assert_eq!(
        (s.status.as_str(), s.reason.as_str()),
        ("exploratory", "declared after the first result")
    );

    // The history is append-only: a rewritten committed file is refused, naming it.
    let text = std::fs::read_to_string(&committed).expect("read");
    std::fs::write(&committed, text.replace("\"first\"", "\"rewritten\"")).expect("tamper");
    let err = declare(&ws, &spec, None).expect_err("refused").to_string();
    assert!(
        err.contains("claims.declared.jsonl") && err.contains("line 1"),
        "{err}"
    );
    // A committed file that is gone while the registry holds declarations is refused too,
    // and nothing is written beside the spec.
    std::fs::remove_file(&committed).expect("remove");
    let err = declare(&ws, &spec, None).expect_err("refused").to_string();
    assert!(err.contains("claims.declared.jsonl"), "{err}");
    assert!(!committed.exists(), "no second history was started");
    std::fs::write(&committed, &text).expect("restore");
    // Nothing was lost: both declarations are still there.
    let reg = Registry::open_read_only(&ws.registry).expect("opens");
    let n = reg
        .query("SELECT count(*) FROM declarations WHERE experiment = 'claims'")
        .expect("query");
    assert_eq!(n.rows[0][0].as_i64(), Some(2));
    let before = reg.claim_status("claims").expect("claims");
    drop(reg);
    // A rebuild restores the declarations and the current claims from the registry's files.
    let (rebuilt, _) = Registry::rebuild(&ws.registry).expect("rebuilds");
    assert_eq!(rebuilt.claim_status("claims").expect("claims"), before);
    drop(rebuilt);

    // A fresh registry (a new clone's) learns the declarations from the committed file: the
    // first declaration still predates the first results of the runs it covered.
    std::fs::write(&spec, SPEC).expect("back to the declared spec");
    let fresh = Workspace {
        registry: dir.path().join("fresh-registry"),
        ..Workspace::at(dir.path())
    };
    run(&fresh, &spec);
    let s = status(&fresh, CLAIM);
    assert_eq!(s.status, "declared", "{s:?}");
}
