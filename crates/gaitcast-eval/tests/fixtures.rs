//! Checks gaitcast-eval against values computed by scikit-learn and SciPy.
//!
//! `tests/fixtures/eval_fixtures.json` is written by `tests/fixtures/make_fixtures.py` (see its
//! docstring for how to regenerate it); every number here must agree to 1e-9.

use gaitcast_eval::{
    Alternative, EvalError, WilcoxonMethod, WilcoxonMethodUsed, WilcoxonOptions, binary_auroc,
    confusion_matrix, delta_from_curves, macro_curve, mean_ci, mean_curve, ovr_macro_auroc,
    repeat_current_auroc, target_window_auroc, wilcoxon, wilcoxon_differences,
};
use serde::Deserialize;

const TOL: f64 = 1e-9;
const FIXTURES: &str = include_str!("fixtures/eval_fixtures.json");

#[derive(Deserialize)]
struct Fixtures {
    binary_auroc: Vec<BinaryCase>,
    ovr_auroc: Vec<OvrCase>,
    confusion: Vec<ConfusionCase>,
    target_window: TargetWindow,
    wilcoxon: Vec<WilcoxonCase>,
    t_interval: Vec<TCase>,
}

#[derive(Deserialize)]
struct BinaryCase {
    name: String,
    scores: Vec<f64>,
    labels: Vec<bool>,
    expected: f64,
}

#[derive(Deserialize)]
struct OvrCase {
    name: String,
    n_classes: usize,
    probs: Vec<f64>,
    labels: Vec<usize>,
    expected: Option<OvrExpected>,
}

#[derive(Deserialize)]
struct OvrExpected {
    #[serde(rename = "macro")]
    macro_auroc: f64,
    per_class: Vec<Option<f64>>,
    classes_used: Vec<usize>,
}

#[derive(Deserialize)]
struct ConfusionCase {
    name: String,
    n_classes: usize,
    probs: Vec<f64>,
    labels: Vec<usize>,
    counts: Vec<Vec<u64>>,
    normalized: Vec<Vec<f64>>,
}

#[derive(Deserialize)]
struct TargetWindow {
    offsets: Vec<i32>,
    n_classes: usize,
    max_repeat: usize,
    users: Vec<WindowUser>,
    expected_mean_curve: Vec<f64>,
    expected_delta: i32,
}

#[derive(Deserialize)]
struct WindowUser {
    labels: Vec<Option<usize>>,
    probs: Vec<f64>,
    expected_curve: Vec<Option<f64>>,
    expected_repeat: Vec<Option<f64>>,
}

#[derive(Deserialize)]
struct WilcoxonCase {
    name: String,
    x: Vec<f64>,
    y: Option<Vec<f64>>,
    alternative: Alternative,
    method: WilcoxonMethod,
    correction: bool,
    expected: WilcoxonExpected,
}

#[derive(Deserialize)]
struct WilcoxonExpected {
    statistic: f64,
    pvalue: f64,
    method_used: WilcoxonMethodUsed,
    n: usize,
    n_zeros: usize,
}

#[derive(Deserialize)]
struct TCase {
    name: String,
    values: Vec<f64>,
    level: f64,
    mean: f64,
    lower: f64,
    upper: f64,
}

fn fixtures() -> Fixtures {
    serde_json::from_str(FIXTURES).expect("eval_fixtures.json parses into the fixture schema")
}

/// The fixture stores float32 scores as decimals that round-trip through f64 to the same f32.
fn f32s(values: &[f64]) -> Vec<f32> {
    values.iter().map(|&v| v as f32).collect()
}

fn assert_close(what: &str, got: f64, want: f64) {
    assert!(
        (got - want).abs() <= TOL,
        "{what}: got {got:.17}, want {want:.17} (|diff| = {:e})",
        (got - want).abs()
    );
}

fn assert_close_opt(what: &str, got: Option<f64>, want: Option<f64>) {
    match (got, want) {
        (Some(g), Some(w)) => assert_close(what, g, w),
        (None, None) => {}
        _ => panic!("{what}: got {got:?}, want {want:?}"),
    }
}

#[test]
fn binary_auroc_matches_sklearn() {
    let f = fixtures();
    assert!(f.binary_auroc.len() >= 7);
    for case in &f.binary_auroc {
        let got = binary_auroc(&f32s(&case.scores), &case.labels)
            .unwrap_or_else(|e| panic!("{}: {e}", case.name));
        assert_close(&case.name, got, case.expected);
    }
}

#[test]
fn ovr_macro_auroc_matches_sklearn() {
    let f = fixtures();
    let mut degenerate = 0;
    for case in &f.ovr_auroc {
        let result = ovr_macro_auroc(&f32s(&case.probs), case.n_classes, &case.labels);
        match (&case.expected, result) {
            (Some(want), Ok(got)) => {
                assert_close(&case.name, got.macro_auroc, want.macro_auroc);
                assert_eq!(got.classes_used, want.classes_used, "{}", case.name);
                assert_eq!(got.per_class.len(), want.per_class.len(), "{}", case.name);
                for (c, (g, w)) in got.per_class.iter().zip(&want.per_class).enumerate() {
                    assert_close_opt(&format!("{} class {c}", case.name), *g, *w);
                }
                assert_eq!(got.n_scored, case.labels.len());
                if want.classes_used.len() < case.n_classes {
                    degenerate += 1;
                }
            }
            (None, Err(EvalError::NoScorableClass { .. })) => degenerate += 1,
            (want, got) => panic!(
                "{}: want {:?}, got {got:?}",
                case.name,
                want.as_ref().map(|w| w.macro_auroc)
            ),
        }
    }
    assert!(
        degenerate >= 2,
        "fixtures must include degenerate class cases"
    );
}

#[test]
fn confusion_matrix_matches_sklearn() {
    let f = fixtures();
    for case in &f.confusion {
        let m = confusion_matrix(&f32s(&case.probs), case.n_classes, &case.labels)
            .unwrap_or_else(|e| panic!("{}: {e}", case.name));
        assert_eq!(m.counts, case.counts, "{}", case.name);
        let normalized = m.row_normalized();
        for (i, (got, want)) in normalized.iter().zip(&case.normalized).enumerate() {
            for (j, (g, w)) in got.iter().zip(want).enumerate() {
                assert_close(&format!("{} [{i}][{j}]", case.name), *g, *w);
            }
        }
    }
}

#[test]
fn target_window_and_repeat_baseline_match_reference() {
    let f = fixtures();
    let tw = &f.target_window;
    let mut curves = Vec::new();
    for (u, user) in tw.users.iter().enumerate() {
        let probs = f32s(&user.probs);
        let curve = target_window_auroc(&probs, &tw.offsets, tw.n_classes, &user.labels)
            .unwrap_or_else(|e| panic!("user {u}: {e}"));
        let curve = macro_curve(&curve);
        assert_eq!(curve.len(), user.expected_curve.len());
        for (o, (g, w)) in curve.iter().zip(&user.expected_curve).enumerate() {
            assert_close_opt(&format!("user {u} offset {}", tw.offsets[o]), *g, *w);
        }

        // The offset-0 estimates, repeated into the future.
        let zero = tw
            .offsets
            .iter()
            .position(|&o| o == 0)
            .expect("offsets include 0");
        let width = tw.offsets.len() * tw.n_classes;
        let now: Vec<f32> = probs
            .chunks_exact(width)
            .flat_map(|step| step[zero * tw.n_classes..(zero + 1) * tw.n_classes].to_vec())
            .collect();
        let repeat = repeat_current_auroc(&now, tw.n_classes, &user.labels, tw.max_repeat)
            .unwrap_or_else(|e| panic!("user {u}: {e}"));
        let repeat = macro_curve(&repeat);
        assert_eq!(repeat.len(), tw.max_repeat + 1);
        for (j, (g, w)) in repeat.iter().zip(&user.expected_repeat).enumerate() {
            assert_close_opt(&format!("user {u} repeat +{j}"), *g, *w);
        }
        assert_eq!(repeat[0], curve[zero], "repeat at 0 is the offset-0 point");
        curves.push(curve);
    }
    let mean = mean_curve(&curves).expect("curves align");
    for (o, (g, w)) in mean.iter().zip(&tw.expected_mean_curve).enumerate() {
        assert_close_opt(&format!("mean offset {}", tw.offsets[o]), *g, Some(*w));
    }
    let delta = delta_from_curves(&tw.offsets, &curves).expect("a defined offset");
    assert_eq!(delta.offset, tw.expected_delta);
}

#[test]
fn wilcoxon_matches_scipy() {
    let f = fixtures();
    let mut methods = std::collections::HashSet::new();
    for case in &f.wilcoxon {
        let options = WilcoxonOptions {
            alternative: case.alternative,
            method: case.method,
            correction: case.correction,
        };
        let got = match &case.y {
            Some(y) => wilcoxon(&case.x, y, &options),
            None => wilcoxon_differences(&case.x, &options),
        }
        .unwrap_or_else(|e| panic!("{}: {e}", case.name));
        let want = &case.expected;
        assert_close(
            &format!("{} statistic", case.name),
            got.statistic,
            want.statistic,
        );
        assert_close(&format!("{} p", case.name), got.p_value, want.pvalue);
        assert_eq!(got.method, want.method_used, "{}", case.name);
        assert_eq!(
            (got.n, got.n_zeros),
            (want.n, want.n_zeros),
            "{}",
            case.name
        );
        methods.insert(format!("{:?}", got.method));
    }
    assert_eq!(
        methods.len(),
        3,
        "fixtures cover exact, permutation and asymptotic"
    );

    let paper = f
        .wilcoxon
        .iter()
        .find(|c| c.name == "five_users_all_favour/auto/greater")
        .expect("the paper's five-user case");
    assert_eq!(paper.expected.pvalue, 0.03125);
}

#[test]
fn t_interval_matches_scipy() {
    let f = fixtures();
    for case in &f.t_interval {
        let ci = mean_ci(&case.values, case.level).unwrap_or_else(|e| panic!("{}: {e}", case.name));
        assert_close(&format!("{} mean", case.name), ci.mean, case.mean);
        assert_close(&format!("{} lower", case.name), ci.lower, case.lower);
        assert_close(&format!("{} upper", case.name), ci.upper, case.upper);
    }
}
