//! Checks `gaitcast_eval::logit_mean_ci` against SciPy's logit-scale t-interval
//! (`tests/fixtures/make_logit_ci_fixtures.py` writes the fixture), and that it stays inside
//! (0, 1) where the plain t-interval does not.

use gaitcast_eval::{logit_mean_ci, mean_ci};
use serde::Deserialize;

const FIXTURES: &str = include_str!("fixtures/logit_ci_fixtures.json");

#[derive(Deserialize)]
struct Fixtures {
    cases: Vec<Case>,
}

#[derive(Deserialize)]
struct Case {
    name: String,
    values: Vec<f64>,
    level: f64,
    mean: f64,
    lower: f64,
    upper: f64,
}

#[test]
fn logit_interval_matches_scipy_and_stays_inside_the_unit_interval() {
    let f: Fixtures = serde_json::from_str(FIXTURES).expect("fixture parses");
    assert!(f.cases.len() >= 10);
    let mut plain_leaves = 0;
    for c in &f.cases {
        let got = logit_mean_ci(&c.values, c.level).unwrap_or_else(|e| panic!("{}: {e}", c.name));
        for (what, g, w) in [
            ("mean", got.mean, c.mean),
            ("lower", got.lower, c.lower),
            ("upper", got.upper, c.upper),
        ] {
            assert!(
                (g - w).abs() <= 1e-12,
                "{} {what}: {g} vs SciPy {w}",
                c.name
            );
        }
        assert!(got.lower > 0.0 && got.upper < 1.0, "{}", c.name);
        let plain = mean_ci(&c.values, c.level).expect("t-interval");
        if plain.upper > 1.0 {
            plain_leaves += 1;
        }
    }
    assert!(
        plain_leaves > 0,
        "a case where the plain t-interval passes 1"
    );
}

#[test]
fn values_outside_the_unit_interval_are_refused() {
    let err = logit_mean_ci(&[0.9, 1.2], 0.95).expect_err("refused");
    assert!(err.to_string().contains("1.2"), "{err}");
}
