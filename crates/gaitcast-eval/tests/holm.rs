//! Checks `gaitcast_eval::holm` against statsmodels' Holm adjustment.
//!
//! `tests/fixtures/holm_fixtures.json` is written by `tests/fixtures/make_holm_fixtures.py`
//! (see its docstring for how to regenerate it): fixed p-value vectors with the adjusted values
//! and rejections of `statsmodels.stats.multitest.multipletests(p, alpha, method="holm")`.

use gaitcast_eval::holm;
use serde::Deserialize;

const TOL: f64 = 1e-12;
const FIXTURES: &str = include_str!("fixtures/holm_fixtures.json");

#[derive(Deserialize)]
struct Fixtures {
    holm: Vec<Case>,
}

#[derive(Deserialize)]
struct Case {
    name: String,
    p: Vec<f64>,
    alpha: f64,
    adjusted: Vec<f64>,
    reject: Vec<bool>,
}

#[test]
fn holm_matches_statsmodels() {
    let f: Fixtures = serde_json::from_str(FIXTURES).expect("holm_fixtures.json parses");
    assert!(f.holm.len() >= 10, "the fixture has its cases");
    let mut some_rejected = false;
    let mut some_kept = false;
    for case in &f.holm {
        let got = holm(&case.p).unwrap_or_else(|e| panic!("{}: {e}", case.name));
        assert_eq!(got.len(), case.adjusted.len(), "{}", case.name);
        for (i, (g, w)) in got.iter().zip(&case.adjusted).enumerate() {
            assert!(
                (g - w).abs() <= TOL,
                "{} [{i}]: got {g:.17}, statsmodels {w:.17}",
                case.name
            );
        }
        let reject: Vec<bool> = got.iter().map(|a| *a <= case.alpha).collect();
        assert_eq!(
            reject, case.reject,
            "{}: rejections at {}",
            case.name, case.alpha
        );
        some_rejected |= reject.iter().any(|r| *r);
        some_kept |= reject.iter().any(|r| !*r);
    }
    assert!(some_rejected && some_kept, "fixtures cover both outcomes");
}
