//! Checks `gaitcast_eval::friedman` against SciPy's `friedmanchisquare`
//! (`tests/fixtures/make_friedman_fixtures.py` writes the fixture).

use gaitcast_eval::friedman;
use serde::Deserialize;

const FIXTURES: &str = include_str!("fixtures/friedman_fixtures.json");

#[derive(Deserialize)]
struct Fixtures {
    cases: Vec<Case>,
}

#[derive(Deserialize)]
struct Case {
    name: String,
    blocks: Vec<Vec<f64>>,
    statistic: f64,
    p: f64,
}

#[test]
fn friedman_matches_scipy() {
    let f: Fixtures = serde_json::from_str(FIXTURES).expect("fixture parses");
    assert!(f.cases.len() >= 10);
    for c in &f.cases {
        let got = friedman(&c.blocks).unwrap_or_else(|e| panic!("{}: {e}", c.name));
        assert!(
            (got.statistic - c.statistic).abs() <= 1e-10 * c.statistic.abs().max(1.0),
            "{}: statistic {} vs SciPy {}",
            c.name,
            got.statistic,
            c.statistic
        );
        assert!(
            (got.p_value - c.p).abs() <= 1e-12,
            "{}: p {} vs SciPy {}",
            c.name,
            got.p_value,
            c.p
        );
    }
}

#[test]
fn too_few_models_or_ragged_blocks_are_refused() {
    assert!(friedman(&[vec![0.9, 0.8], vec![0.7, 0.6]]).is_err());
    let err = friedman(&[vec![0.9, 0.8, 0.7], vec![0.7, 0.6]]).expect_err("ragged");
    assert!(err.to_string().contains("user 1"), "{err}");
}
