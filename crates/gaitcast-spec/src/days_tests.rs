//! Declared tests of the self-labelling days (`days-tests:`): which days of which arm are
//! tested against which, in which direction, and the equivalence margin of an arm against
//! another, written in the experiment file before its results.
//!
//! As `compare:`, an analysis choice: never part of a run's identity.
//!
//! ```yaml
//! days-tests:
//!   alpha: 0.05
//!   improves:            # one-sided: day `to` > day `from`, Holm over this list
//!     - { arm: ground-truth, from: 0, to: 2 }
//!     - { arm: self-label, from: 0, to: 2 }
//!   versus:              # two-sided, Hodges–Lehmann with its exact interval, ±margin
//!     - { arm: self-label, against: ground-truth, days: [1, 2], margin: 0.01 }
//! ```
//!
//! Every test is over users: each user's orderings are averaged first (the unit of inference
//! is the new user), then the exact Wilcoxon signed-rank test runs over the users that have
//! both sides.

use crate::error::Problems;
use crate::path::FieldPath;
use crate::spec::{ArmKind, DaysProtocol};
use serde::Deserialize;

/// The raw block.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub(crate) struct RawDaysTests {
    #[serde(default = "default_alpha")]
    pub alpha: f64,
    #[serde(default)]
    pub improves: Vec<RawImproves>,
    #[serde(default)]
    pub versus: Vec<RawVersus>,
}

fn default_alpha() -> f64 {
    0.05
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub(crate) struct RawImproves {
    pub arm: String,
    pub from: i64,
    pub to: i64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub(crate) struct RawVersus {
    pub arm: String,
    pub against: String,
    pub days: Vec<i64>,
    pub margin: f64,
}

/// Day `to` of `arm` is higher than day `from` (one-sided).
#[derive(Debug, Clone, PartialEq)]
pub struct Improves {
    pub arm: ArmKind,
    pub from: usize,
    pub to: usize,
}

/// `arm − against` on each of `days`: two-sided, with the Hodges–Lehmann estimate, its exact
/// 95 % interval and the equivalence margin.
#[derive(Debug, Clone, PartialEq)]
pub struct Versus {
    pub arm: ArmKind,
    pub against: ArmKind,
    pub days: Vec<usize>,
    pub margin: f64,
}

/// The declared tests of the days.
#[derive(Debug, Clone, PartialEq)]
pub struct DaysTests {
    pub alpha: f64,
    /// Holm-adjusted together.
    pub improves: Vec<Improves>,
    pub versus: Vec<Versus>,
}

fn arm_named(name: &str) -> Option<ArmKind> {
    [
        ArmKind::GroundTruth,
        ArmKind::SelfLabel,
        ArmKind::SelfLabelWalking,
        ArmKind::Unlabelled,
        ArmKind::Thresholded,
    ]
    .into_iter()
    .find(|a| a.name() == name)
}

/// Checks the block against the protocol: arms it runs, days it has.
pub(crate) fn check(raw: &RawDaysTests, days: &DaysProtocol, p: &mut Problems) -> DaysTests {
    let at = FieldPath::root().key("days-tests");
    if !(raw.alpha > 0.0 && raw.alpha < 1.0) {
        p.push(
            at.key("alpha"),
            format!("alpha must be in (0, 1), got {}", raw.alpha),
        );
    }
    let arm = |p: &mut Problems, path: FieldPath, name: &str| -> Option<ArmKind> {
        match arm_named(name) {
            Some(a) if days.arms.contains(&a) => Some(a),
            Some(_) => {
                p.push(
                    path,
                    format!("arm `{name}` is not among the protocol's arms"),
                );
                None
            }
            None => {
                p.push(
                    path,
                    format!(
                        "unknown arm `{name}` (ground-truth, self-label, self-label-walking, unlabelled, thresholded)"
                    ),
                );
                None
            }
        }
    };
    let day = |p: &mut Problems, path: FieldPath, d: i64| -> Option<usize> {
        if d < 0 || d as usize >= days.days {
            p.push(
                path,
                format!("day {d} is not a day of the protocol (0..{})", days.days),
            );
            None
        } else {
            Some(d as usize)
        }
    };
    let mut improves = Vec::new();
    for (i, t) in raw.improves.iter().enumerate() {
        let here = at.key("improves").index(i);
        let a = arm(p, here.key("arm"), &t.arm);
        let from = day(p, here.key("from"), t.from);
        let to = day(p, here.key("to"), t.to);
        if let (Some(arm), Some(from), Some(to)) = (a, from, to) {
            if from == to {
                p.push(here, format!("day {from} against itself"));
            } else {
                improves.push(Improves { arm, from, to });
            }
        }
    }
    let mut versus = Vec::new();
    for (i, t) in raw.versus.iter().enumerate() {
        let here = at.key("versus").index(i);
        let a = arm(p, here.key("arm"), &t.arm);
        let b = arm(p, here.key("against"), &t.against);
        if t.days.is_empty() {
            p.push(here.key("days"), "days must list at least one day");
        }
        let ds: Vec<Option<usize>> = t
            .days
            .iter()
            .enumerate()
            .map(|(j, d)| day(p, here.key("days").index(j), *d))
            .collect();
        if !(t.margin.is_finite() && t.margin > 0.0) {
            p.push(
                here.key("margin"),
                format!("margin must be positive, got {}", t.margin),
            );
        }
        if let (Some(arm), Some(against)) = (a, b) {
            if arm == against {
                p.push(here, format!("arm `{}` against itself", arm.name()));
            } else if ds.iter().all(Option::is_some) {
                versus.push(Versus {
                    arm,
                    against,
                    days: ds.into_iter().flatten().collect(),
                    margin: t.margin,
                });
            }
        }
    }
    DaysTests {
        alpha: raw.alpha,
        improves,
        versus,
    }
}
