use super::*;
use gaitcast_report::{
    CurvePoint, DeclaredComparison, RunInfo, SuitTransitionRow, SuitUserRow, UserScore,
};

const USERS: [&str; 4] = ["p01", "p02", "p03", "p04"];

fn data(tcn: [f64; 4], rf: [f64; 4], curve: &[(i32, f64, f64)], delta: i32) -> ExperimentData {
    let mut runs = Vec::new();
    let mut user_auroc = Vec::new();
    for (model, arch, values) in [("rf", "random-forest", rf), ("tcn", "tcn", tcn)] {
        for (u, v) in USERS.iter().zip(values) {
            runs.push(RunInfo {
                run_id: format!("{model}-{u}"),
                model: model.into(),
                arch: arch.into(),
                user: Some((*u).into()),
                seed: Some(0),
                status: "done".into(),
                ..Default::default()
            });
            user_auroc.push(UserScore {
                model: model.into(),
                user: (*u).into(),
                auroc: v,
                seed: Some(0),
            });
        }
    }
    let mut offset_curves = Vec::new();
    for &(offset, auroc, repeat) in curve {
        for (kind, v) in [(CurveKind::Model, auroc), (CurveKind::Repeat, repeat)] {
            offset_curves.push(CurvePoint {
                model: "tcn".into(),
                offset,
                auroc: v,
                kind,
                ci_low: None,
                ci_high: None,
            });
        }
    }
    ExperimentData {
        name: "quick-hugadb".into(),
        description: None,
        spec_yaml: String::new(),
        code_version: String::new(),
        dataset: "data/hugadb-v1".into(),
        dataset_fingerprint: String::new(),
        synthetic: false,
        generated_at: None,
        classes: vec!["SA".into(), "LG".into(), "SD".into()],
        runs,
        user_auroc,
        metric_scores: Vec::new(),
        comparisons: vec![DeclaredComparison {
            model: "tcn".into(),
            against: "rf".into(),
            alternative: Alternative::Greater,
            metric: "auroc".into(),
            offset: 0,
            claim: None,
        }],
        comparisons_note: None,
        offset_curves,
        rate_hz: 30.0,
        delta: Some(delta),
        confusion: Vec::new(),
        timeline: None,
        days: Vec::new(),
        days_tests: Vec::new(),
        pseudo_labels: Vec::new(),
        selection: Vec::new(),
        train_curves: Vec::new(),
        suit: USERS
            .iter()
            .map(|u| SuitUserRow {
                model: "tcn".into(),
                user: (*u).into(),
                accuracy: Some(0.8),
                latency_median_s: Some(0.5),
                eval_id: Some("e1".into()),
                steady: 100,
                steady_correct: 90,
                transition_steps: 10,
                transition_correct: 5,
                with_first_step: 4,
                before: 1,
                lag_median_steps: Some(0.0),
                lag_median_s: Some(0.1),
                ..Default::default()
            })
            .collect(),
        suit_transitions: USERS
            .iter()
            .map(|u| SuitTransitionRow {
                model: "tcn".into(),
                user: (*u).into(),
                transition: "LG>SA".into(),
                steps: 10,
                correct: 5,
                switches: 4,
                before: 1,
                ..Default::default()
            })
            .collect(),
        suit_lags: Vec::new(),
        not_learned: Vec::new(),
        partial_classes: Vec::new(),
        external_auroc: Vec::new(),
        external_dataset: None,
    }
}

fn suit(accuracy: f64, majority: f64) -> SuitLine {
    SuitLine {
        model: "tcn".into(),
        steps: 120,
        scored: 100,
        accuracy: Some(accuracy),
        majority: Some(("LG".into(), majority)),
        switches: 10,
        missed: 1,
        latency_median_s: Some(0.4),
        latency_mean_s: Some(0.6),
        per_user: Vec::new(),
        step_level: None,
    }
}

fn shown(h: &Headline) -> Vec<Status> {
    h.effects.iter().map(|e| e.status).collect()
}

#[test]
fn paper_like_numbers_show_every_effect_and_say_what_four_users_cannot() {
    let curve = [
        (-23, 0.95, 0.90),
        (0, 0.92, 0.92),
        (10, 0.88, 0.87),
        (30, 0.82, 0.79),
        (60, 0.76, 0.65),
    ];
    let d = data(
        [0.94, 0.86, 0.70, 0.98],
        [0.92, 0.82, 0.65, 0.95],
        &curve,
        -23,
    );
    let h = from_report(&d, Some(suit(0.8, 0.6)));
    assert_eq!(h.users, USERS.map(String::from));
    let tcn = h.model("tcn").expect("tcn");
    assert!((tcn.mean.expect("mean") - 0.87).abs() < 1e-12);
    assert!(tcn.ci.is_some_and(|(lo, hi)| lo < 0.87 && 0.87 < hi));
    let t = &h.tests[0];
    // Four positive differences of distinct size: W+ = 1 + 2 + 3 + 4, exact p = 1/16.
    assert_eq!((t.n, t.higher, t.statistic), (4, 4, Some(10.0)));
    assert!((t.p.expect("p") - 0.0625).abs() < 1e-12);
    assert!((t.smallest_p - 0.0625).abs() < 1e-12);
    // Every effect points the paper's way, but the one declared test cannot pass with four
    // users, and the others are not tested: none is shown.
    assert_eq!(shown(&h), [Status::SameDirection; 5]);
    assert_eq!(h.count(Status::Shown), 0);
    assert!(
        h.summary().contains("On these 4 users: 0 effect(s) shown"),
        "{}",
        h.summary()
    );
    let text = h.to_string();
    for want in [
        "quick-hugadb on data/hugadb-v1: 4 held-out users (p01, p02, p03, p04), seed 0",
        "W+ = 10, p = 0.0625",
        "n = 4 users: the smallest exact p is 1/16 = 0.0625, so this test cannot reach p < 0.05",
        "δ = -23 samples (-0.77 s), AUROC 0.950 there; 0.920 at k",
        "tcn, estimate at k repeated",
        "step accuracy 0.800 over 100 scored steps (chance 0.333, always LG 0.600)",
        "mode switches: 10, missed 1",
        // Each of the 4 users: 90 of 100 steady steps, 5 of 10 transition steps, 1 of 4
        // switches ahead of the first new-mode step (equal values: the intervals collapse).
        "step level (mean over users, 95% CI): steady 0.900 [0.900, 0.900] over 400 steps, transition 0.500 [0.500, 0.500] over 40 steps",
        "recognised before the first new-mode step 0.250 [0.250, 0.250]; median lag +0.0 [+0.0, +0.0] steps, +0.10 [+0.10, +0.10] s",
        "per transition (step accuracy / recognised before): LG>SA 0.500 / 0.250",
        "[same direction] tcn > rf at the current time: mean AUROC 0.870 vs 0.835, higher on 4 of 4 users; with 4 users no exact test can reach p < 0.05",
        "0.920 → 0.880 → 0.820 → 0.760 (not tested)",
        "0.920 → 0.880 → 0.820 → 0.760",
    ] {
        assert!(text.contains(want), "missing {want:?} in\n{text}");
    }
}

/// An effect is shown only by its declared test passing at α (Holm over the declared set);
/// the same numbers with a test that does not pass are the same direction, never shown.
#[test]
fn only_a_passing_declared_test_shows_an_effect() {
    let curve = [(0, 0.92, 0.92), (10, 0.88, 0.87)];
    let d = data(
        [0.94, 0.86, 0.70, 0.98],
        [0.92, 0.82, 0.65, 0.95],
        &curve,
        -3,
    );
    let mut h = from_report(&d, None);
    assert_eq!(h.effects[0].status, Status::SameDirection);
    h.tests[0].p = Some(0.01);
    h.tests[0].p_holm = 0.01;
    h.tests[0].smallest_p = 0.001;
    // A passing test that no declaration predates is exploratory: it shows nothing.
    assert!(!h.tests[0].declared);
    let first = &effects(&h)[0];
    assert_eq!(first.status, Status::SameDirection);
    assert!(first.detail.contains("exploratory"), "{}", first.detail);
    h.tests[0].declared = true;
    assert_eq!(effects(&h)[0].status, Status::Shown);
    h.tests[0].p_holm = 0.06;
    assert_eq!(effects(&h)[0].status, Status::SameDirection);
    h.tests.clear();
    let first = &effects(&h)[0];
    assert_eq!(first.status, Status::SameDirection);
    assert!(first.detail.contains("no test stated"), "{}", first.detail);
}

#[test]
fn numbers_against_the_paper_are_marked_not_shown() {
    // The forest is higher, the curve rises at +30, repeating is better at +60, δ lies in
    // the future, and the suit does no better than always answering LG.
    let curve = [
        (0, 0.90, 0.90),
        (5, 0.91, 0.89),
        (10, 0.85, 0.84),
        (30, 0.86, 0.80),
        (60, 0.70, 0.72),
    ];
    let d = data(
        [0.80, 0.80, 0.60, 0.90],
        [0.85, 0.82, 0.66, 0.91],
        &curve,
        5,
    );
    let h = from_report(&d, Some(suit(0.55, 0.6)));
    assert_eq!(shown(&h), [Status::NotShown; 5]);
    assert_eq!(h.count(Status::SameDirection), 0);
    assert_eq!(h.tests[0].higher, 0);
    let text = h.to_string();
    assert!(text.contains("[NOT SHOWN     ] δ < 0"), "{text}");
}

#[test]
fn missing_numbers_are_said_and_never_counted_as_shown() {
    let mut d = data([0.9; 4], [0.8; 4], &[(0, 0.9, 0.9)], 0);
    d.delta = None;
    let h = from_report(&d, None);
    // No future offsets and no δ: those cannot be told; no suit replay: no suit claim.
    assert_eq!(
        shown(&h),
        [
            Status::SameDirection,
            Status::CannotTell,
            Status::CannotTell,
            Status::CannotTell
        ]
    );
    assert!(h.to_string().contains("[cannot tell   ]"));
}
