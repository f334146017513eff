//! The Hodges–Lehmann estimate and its exact interval against R's
//! `wilcox.test(d, conf.int = TRUE, exact = TRUE)`.
//!
//! `tests/fixtures/hl_fixtures.json` is written by `tests/fixtures/make_hl_fixtures.R`; every
//! estimate and bound must agree to 1e-12, and the exact two-sided Wilcoxon p-value of the same
//! differences to 1e-12 as well.

use gaitcast_eval::{Alternative, WilcoxonMethod, WilcoxonOptions, hodges_lehmann};
use serde::Deserialize;

const FIXTURES: &str = include_str!("fixtures/hl_fixtures.json");

#[derive(Deserialize)]
struct Fixtures {
    cases: Vec<Case>,
}

#[derive(Deserialize)]
struct Case {
    name: String,
    d: Vec<f64>,
    level: f64,
    /// R's achieved confidence level (`attr(conf.int, "conf.level")`).
    achieved: f64,
    estimate: f64,
    low: f64,
    high: f64,
    p_two_sided: f64,
}

#[test]
fn hodges_lehmann_matches_r() {
    let f: Fixtures = serde_json::from_str(FIXTURES).expect("hl_fixtures.json parses");
    assert!(f.cases.len() >= 20, "{} cases", f.cases.len());
    for c in &f.cases {
        let hl = hodges_lehmann(&c.d, c.level).expect(&c.name);
        for (what, ours, r) in [
            ("estimate", hl.estimate, c.estimate),
            ("low", hl.low, c.low),
            ("high", hl.high, c.high),
        ] {
            assert!(
                (ours - r).abs() <= 1e-12,
                "{}: {what} {ours} against R's {r}",
                c.name
            );
        }
        // R reports the asked level unless the achieved one falls short of it by more than
        // α/2 (then it warns and reports the achieved one, to two digits).
        let alpha = 1.0 - c.level;
        if c.achieved < c.level {
            assert!(
                (hl.level - c.achieved).abs() <= 0.005 + 1e-12,
                "{}: achieved {} against R's {}",
                c.name,
                hl.level,
                c.achieved
            );
        } else {
            assert!(
                hl.level > c.level - alpha / 2.0,
                "{}: level {}",
                c.name,
                hl.level
            );
        }
        if c.d.len() > 1 {
            let w = gaitcast_eval::wilcoxon_differences(
                &c.d,
                &WilcoxonOptions {
                    alternative: Alternative::TwoSided,
                    method: WilcoxonMethod::Exact,
                    correction: false,
                },
            )
            .expect(&c.name);
            assert!(
                (w.p_value - c.p_two_sided).abs() <= 1e-12,
                "{}: p {} against R's {}",
                c.name,
                w.p_value,
                c.p_two_sided
            );
        }
    }
}
