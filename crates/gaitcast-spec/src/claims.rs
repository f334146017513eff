//! The claims an experiment makes: each declared comparison (`compare:`) and each declared test
//! of the self-labelling days (`days-tests:`), named by one canonical text and tied to the
//! recipe of the models whose runs it reads.
//!
//! A claim is *declared* when a declaration (`gaitcast experiment declare`) holding the same
//! claim with the same recipe predates the first stored result of every run it uses; the
//! registry judges that (view `claim_status`). The recipe is a SHA-256 over the canonical JSON of
//! the models' specs (every hyper-parameter, defaults filled in), so editing a recipe after a
//! result leaves the old declaration behind; a days test's recipe also covers the protocol.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::days_tests::{DaysTests, Improves, Versus};
use crate::plan::canonical_string;
use crate::spec::Spec;

/// One claim of an experiment.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Claim {
    /// The canonical text, e.g. `compare tcn > rf auroc@0`.
    pub claim: String,
    /// `compare` or `days-test`.
    pub kind: String,
    /// The models whose runs the claim reads.
    pub models: Vec<String>,
    /// SHA-256 (hex) of those models' recipes (and the protocol, for a days test).
    pub recipe_sha256: String,
}

/// The canonical text of a comparison.
pub fn comparison_claim(c: &crate::Comparison) -> String {
    let sign = match c.alternative {
        crate::Alternative::Greater => ">",
        crate::Alternative::Less => "<",
        crate::Alternative::TwoSided => "<>",
    };
    format!(
        "compare {} {sign} {} {}@{}",
        c.model,
        c.against,
        c.metric.name(),
        c.offset
    )
}

/// The canonical text of a days test `improves` (declared at level `alpha`).
pub fn improves_claim(i: &Improves, alpha: f64) -> String {
    format!(
        "days-test {} day {} > day {} (alpha {alpha})",
        i.arm.name(),
        i.to,
        i.from
    )
}

/// The canonical text of a days test `versus` on `day`.
pub fn versus_claim(v: &Versus, day: usize) -> String {
    format!(
        "days-test {} - {} day {day} (margin {})",
        v.arm.name(),
        v.against.name(),
        v.margin
    )
}

/// The canonical texts of the days tests, in their order in the report.
pub fn days_test_claims(t: &DaysTests) -> Vec<String> {
    let mut out: Vec<String> = t
        .improves
        .iter()
        .map(|i| improves_claim(i, t.alpha))
        .collect();
    for v in &t.versus {
        out.extend(v.days.iter().map(|&day| versus_claim(v, day)));
    }
    out
}

impl Spec {
    /// Every claim of this spec, in file order (comparisons, then days tests).
    pub fn claims(&self) -> Vec<Claim> {
        let recipe = |models: &[&str], with_protocol: bool| {
            let mut h = Sha256::new();
            for name in models {
                let spec = self
                    .models()
                    .iter()
                    .find(|m| m.name == *name)
                    .map(|m| canonical_string(&m.spec.to_json()))
                    .unwrap_or_default();
                h.update(name.as_bytes());
                h.update([0]);
                h.update(spec.as_bytes());
                h.update([0]);
            }
            if with_protocol {
                h.update(format!("{:?}", self.protocol()).as_bytes());
            }
            hex::encode(h.finalize())
        };
        let mut out: Vec<Claim> = self
            .comparisons()
            .iter()
            .map(|c| Claim {
                claim: comparison_claim(c),
                kind: "compare".into(),
                models: vec![c.model.clone(), c.against.clone()],
                recipe_sha256: recipe(&[&c.model, &c.against], false),
            })
            .collect();
        if let Some(t) = self.days_tests() {
            let models: Vec<&str> = self.models().iter().map(|m| m.name.as_str()).collect();
            for claim in days_test_claims(t) {
                out.push(Claim {
                    claim,
                    kind: "days-test".into(),
                    models: models.iter().map(|m| m.to_string()).collect(),
                    recipe_sha256: recipe(&models, true),
                });
            }
        }
        out
    }
}
