//! An experiment's headline: the few numbers that say whether it shows the paper's effects,
//! as `gaitcast quickstart` prints them.
//!
//! Everything comes from the report's own data ([`crate::report::gather`]), so the headline and
//! the HTML page cannot disagree: per model the macro AUROC at the current time `k` per user
//! (each user's seeds averaged first, the user being the unit) with the mean and its 95 %
//! Student-t interval over users; the declared comparisons tested as the report tests them
//! (paired Wilcoxon signed-rank in the declared direction, Holm over the declared list), with
//! the smallest p-value the number of users allows; δ ([`gaitcast_registry::Registry::delta`]);
//! the target window's AUROC at future offsets against the repeat-the-estimate-at-`k`
//! baselines; the fit check; and the suit pipeline's replay (step accuracy against chance and
//! against always answering the commonest class, switch latency). [`Headline::effects`] states,
//! claim by claim, whether these numbers show the paper's effect, or why it cannot be told.

use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;

use gaitcast_eval::{Alternative, declared_test, holm_declared};
use gaitcast_registry::Registry;
use gaitcast_report::{CurveKind, ExperimentData};

use crate::error::AnalysisError;

/// The future offsets (samples) the headline reads off the target window: +0.33, +1 and +2 s at
/// 30 Hz, as the paper discusses them.
pub const FUTURE_OFFSETS: [i32; 3] = [10, 30, 60];

/// The 95 % level of every interval.
const LEVEL: f64 = 0.95;

/// One model's AUROC at `k`.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelLine {
    pub model: String,
    pub arch: String,
    /// Per user, in user order: the mean over the user's seeds.
    pub per_user: Vec<(String, f64)>,
    /// Mean over users and its 95 % logit t-interval (inside (0, 1)) (none with fewer than two users).
    pub mean: Option<f64>,
    pub ci: Option<(f64, f64)>,
}

/// One declared comparison, tested as the report tests it.
#[derive(Debug, Clone, PartialEq)]
pub struct TestLine {
    pub model: String,
    pub against: String,
    pub alternative: Alternative,
    pub metric: String,
    pub offset: i32,
    /// Users both models scored.
    pub n: usize,
    /// Users on which `model` is higher than `against`.
    pub higher: usize,
    /// W+ (one-sided) or min(W+, W−) (two-sided), and the p-value; `None` when the test could
    /// not be computed (then `note` says why).
    pub statistic: Option<f64>,
    pub p: Option<f64>,
    /// Holm-adjusted over the declared list (a test that could not run counts as p = 1).
    pub p_holm: f64,
    /// The smallest p-value an exact test over `n` users can give: 1/2ⁿ one-sided, 2/2ⁿ
    /// two-sided.
    pub smallest_p: f64,
    pub note: Option<String>,
    /// Whether a declaration predates every result the test reads (the registry's
    /// `claim_status`); an undeclared test is exploratory and never shows an effect.
    pub declared: bool,
    /// The claim's status with its reason and dates.
    pub status: String,
}

/// One future offset of the target window.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowPoint {
    pub offset: i32,
    /// The network's own estimate at this offset (mean over users).
    pub auroc: Option<f64>,
    /// Per model: its estimate at `k` repeated for this offset (mean over users).
    pub repeats: Vec<(String, Option<f64>)>,
}

/// The target window of the first network model.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowLine {
    pub model: String,
    pub rate_hz: f64,
    /// δ in samples and the mean AUROC there.
    pub delta: Option<(i32, f64)>,
    /// The mean AUROC at `k` (offset 0) on the same curve.
    pub at_k: Option<f64>,
    pub points: Vec<WindowPoint>,
}

/// The suit pipeline replayed on the held-out users.
#[derive(Debug, Clone, PartialEq)]
pub struct SuitLine {
    pub model: String,
    pub steps: u64,
    /// Steps with a ground truth (the others fall on excluded samples).
    pub scored: u64,
    pub accuracy: Option<f64>,
    /// The commonest true class of the scored steps and its share: the accuracy of always
    /// answering it.
    pub majority: Option<(String, f64)>,
    pub switches: u64,
    pub missed: u64,
    pub latency_median_s: Option<f64>,
    pub latency_mean_s: Option<f64>,
    /// Per user: accuracy and median switch latency.
    pub per_user: Vec<(String, Option<f64>, Option<f64>)>,
}

/// The significance level of the headline's words.
pub const ALPHA: f64 = 0.05;

/// What the numbers say of one of the paper's claims. An effect is *shown* only when its
/// declared test passes at [`ALPHA`] (Holm-adjusted over the declared set); numbers that point
/// the paper's way without such a test are *the same direction*, never shown.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// The declared test passes at α.
    Shown,
    /// The numbers point the paper's way, with no declared test or one that does not pass.
    SameDirection,
    /// The numbers point against the paper.
    NotShown,
    /// The numbers to tell are missing.
    CannotTell,
}

impl Status {
    /// The mark the headline prints.
    pub fn mark(self) -> &'static str {
        match self {
            Status::Shown => "shown         ",
            Status::SameDirection => "same direction",
            Status::NotShown => "NOT SHOWN     ",
            Status::CannotTell => "cannot tell   ",
        }
    }
}

/// What one of the paper's claims reads in these numbers.
#[derive(Debug, Clone, PartialEq)]
pub struct Effect {
    pub claim: String,
    pub status: Status,
    pub detail: String,
}

/// The status of an untested claim whose direction is `holds` (`None`: cannot tell).
fn untested(holds: Option<bool>) -> Status {
    match holds {
        Some(true) => Status::SameDirection,
        Some(false) => Status::NotShown,
        None => Status::CannotTell,
    }
}

/// The headline of one experiment.
#[derive(Debug, Clone, PartialEq)]
pub struct Headline {
    pub experiment: String,
    pub dataset: String,
    pub synthetic: bool,
    /// Every user scored at `k`, in order, and the seeds seen.
    pub users: Vec<String>,
    pub seeds: Vec<u64>,
    pub models: Vec<ModelLine>,
    pub tests: Vec<TestLine>,
    pub window: Option<WindowLine>,
    pub suit: Option<SuitLine>,
    /// Trained network models, and those the fit check flagged as not learned.
    pub networks_trained: usize,
    pub not_learned: usize,
    pub effects: Vec<Effect>,
}

/// The headline of `experiment` from the registry: the report's data plus the suit replay's
/// class shares.
pub fn gather(root: &Path, reg: &Registry, experiment: &str) -> Result<Headline, AnalysisError> {
    // The headline shows no timeline, so what the page would leave out does not concern it.
    let data = crate::report::gather(root, reg, experiment, &mut |_| {})?;
    let suit = match suit_model(&data) {
        Some(model) => Some(suit_pooled(reg, &data, &model)?),
        None => None,
    };
    Ok(from_report(&data, suit))
}

/// The headline of a gathered report; `suit` is the pooled suit replay of the network model
/// ([`gather`] reads it from the registry), per-user rows are taken from `data`.
pub fn from_report(data: &ExperimentData, suit: Option<SuitLine>) -> Headline {
    let arch: BTreeMap<&str, &str> = data
        .runs
        .iter()
        .map(|r| (r.model.as_str(), r.arch.as_str()))
        .collect();
    // (model, user) -> the user's seed values.
    let mut per: BTreeMap<(&str, &str), Vec<f64>> = BTreeMap::new();
    let mut users: Vec<String> = Vec::new();
    let mut seeds: Vec<u64> = Vec::new();
    for u in data.user_auroc.iter().filter(|u| u.auroc.is_finite()) {
        per.entry((u.model.as_str(), u.user.as_str()))
            .or_default()
            .push(u.auroc);
        if !users.contains(&u.user) {
            users.push(u.user.clone());
        }
        if let Some(s) = u.seed
            && !seeds.contains(&s)
        {
            seeds.push(s);
        }
    }
    users.sort();
    seeds.sort_unstable();
    let values: BTreeMap<(&str, &str), f64> = per
        .iter()
        .map(|(k, v)| (*k, v.iter().sum::<f64>() / v.len() as f64))
        .collect();
    let mut model_names: Vec<&str> = values.keys().map(|(m, _)| *m).collect();
    model_names.dedup();
    let models: Vec<ModelLine> = model_names
        .iter()
        .map(|&m| {
            let per_user: Vec<(String, f64)> = users
                .iter()
                .filter_map(|u| Some((u.clone(), *values.get(&(m, u.as_str()))?)))
                .collect();
            let v: Vec<f64> = per_user.iter().map(|(_, x)| *x).collect();
            let ci = gaitcast_eval::logit_mean_ci(&v, LEVEL).ok();
            ModelLine {
                model: m.to_owned(),
                arch: arch.get(m).copied().unwrap_or_default().to_owned(),
                mean: (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64),
                ci: ci.map(|c| (c.lower, c.upper)),
                per_user,
            }
        })
        .collect();

    let tests = declared_tests(data, &values, &users);
    let window = window(data, &arch);
    let networks: Vec<_> = data
        .runs
        .iter()
        .filter(|r| r.arch != "random-forest" && r.status == "done")
        .collect();
    let mut headline = Headline {
        experiment: data.name.clone(),
        dataset: data.dataset.clone(),
        synthetic: data.synthetic,
        users,
        seeds,
        models,
        tests,
        window,
        suit: suit.map(|mut s| {
            s.per_user = data
                .suit
                .iter()
                .filter(|r| r.model == s.model)
                .map(|r| (r.user.clone(), r.accuracy, r.latency_median_s))
                .collect();
            s
        }),
        networks_trained: networks.len(),
        not_learned: data.not_learned.len(),
        effects: Vec::new(),
    };
    headline.effects = effects(&headline);
    headline
}

/// The declared comparisons as the report tests them, through the same functions
/// ([`declared_test`], [`holm_declared`]): per user the seed mean, paired over the users both
/// models scored, Wilcoxon in the declared direction, Holm over the declared list.
fn declared_tests(
    data: &ExperimentData,
    auroc: &BTreeMap<(&str, &str), f64>,
    users: &[String],
) -> Vec<TestLine> {
    let mut lines = Vec::new();
    for c in &data.comparisons {
        let other: BTreeMap<(&str, &str), f64>;
        let values = if c.metric == "auroc" && c.offset == 0 {
            auroc
        } else {
            let mut per: BTreeMap<(&str, &str), Vec<f64>> = BTreeMap::new();
            for s in data
                .metric_scores
                .iter()
                .filter(|s| s.metric == c.metric && s.offset == c.offset && s.value.is_finite())
            {
                per.entry((s.model.as_str(), s.user.as_str()))
                    .or_default()
                    .push(s.value);
            }
            other = per
                .into_iter()
                .map(|(k, v)| (k, v.iter().sum::<f64>() / v.len() as f64))
                .collect();
            &other
        };
        let t = declared_test(values, users, &c.model, &c.against, c.alternative);
        let n = t.paired.len();
        let test = t.result.map_err(|e| e.to_string());
        let sides = if c.alternative == Alternative::TwoSided {
            2.0
        } else {
            1.0
        };
        lines.push(TestLine {
            model: c.model.clone(),
            against: c.against.clone(),
            alternative: c.alternative,
            metric: c.metric.clone(),
            offset: c.offset,
            n,
            higher: t.paired.x_higher(),
            statistic: test.as_ref().ok().map(|t| t.statistic),
            p: test.as_ref().ok().map(|t| t.p_value),
            p_holm: 1.0,
            smallest_p: (sides / 2f64.powi(n as i32)).min(1.0),
            note: test.err(),
            declared: c.is_declared(),
            status: gaitcast_report::ClaimState::detail_of(c.claim.as_ref()),
        });
    }
    // The family is the declared list; a test that could not run counts as p = 1 there.
    let family: Vec<Option<f64>> = lines.iter().map(|l| l.p).collect();
    if let Ok(adjusted) = holm_declared(&family) {
        for (l, a) in lines.iter_mut().zip(adjusted) {
            l.p_holm = a;
        }
    }
    lines
}

/// The first network model's target window at the future offsets, with every model's repeat
/// baseline there.
fn window(data: &ExperimentData, arch: &BTreeMap<&str, &str>) -> Option<WindowLine> {
    let model = data
        .offset_curves
        .iter()
        .find(|c| c.kind == CurveKind::Model)
        .map(|c| c.model.clone())?;
    let at = |m: &str, kind: CurveKind, offset: i32| {
        data.offset_curves
            .iter()
            .find(|c| c.model == m && c.kind == kind && c.offset == offset)
            .map(|c| c.auroc)
    };
    // The network's own repeat first, then the other models' in name order.
    let mut repeat_models: Vec<&str> = vec![model.as_str()];
    let mut others: Vec<&str> = arch
        .keys()
        .copied()
        .filter(|m| *m != model.as_str())
        .collect();
    others.sort_unstable();
    repeat_models.extend(others);
    let points = FUTURE_OFFSETS
        .iter()
        .filter(|&&o| data.offset_curves.iter().any(|c| c.offset == o))
        .map(|&offset| WindowPoint {
            offset,
            auroc: at(&model, CurveKind::Model, offset),
            repeats: repeat_models
                .iter()
                .map(|m| ((*m).to_owned(), at(m, CurveKind::Repeat, offset)))
                .filter(|(_, v)| v.is_some())
                .collect(),
        })
        .collect();
    Some(WindowLine {
        delta: data
            .delta
            .and_then(|d| Some((d, at(&model, CurveKind::Model, d)?))),
        at_k: at(&model, CurveKind::Model, 0),
        rate_hz: data.rate_hz,
        model,
        points,
    })
}

/// The network model whose suit replay the headline reports: the first one the report's suit
/// rows name that is not a forest.
fn suit_model(data: &ExperimentData) -> Option<String> {
    let forests: Vec<&str> = data
        .runs
        .iter()
        .filter(|r| r.arch == "random-forest")
        .map(|r| r.model.as_str())
        .collect();
    data.suit
        .iter()
        .find(|r| !forests.contains(&r.model.as_str()))
        .map(|r| r.model.clone())
}

/// The suit replay of `model` pooled over its users, from the evaluations the report chose
/// (its most recent per model), with the class shares of the scored steps.
fn suit_pooled(
    reg: &Registry,
    data: &ExperimentData,
    model: &str,
) -> Result<SuitLine, AnalysisError> {
    let mut evals: Vec<&str> = data
        .suit
        .iter()
        .filter(|r| r.model == model)
        .filter_map(|r| r.eval_id.as_deref())
        .collect();
    evals.sort_unstable();
    evals.dedup();
    // The experiment's models of that name, replayed in those evaluations.
    let marks = vec!["?"; evals.len()].join(", ");
    let chosen = format!(
        "model_id IN (SELECT md.model_id FROM experiment_runs e JOIN models md USING (run_id) \
         JOIN runs r USING (run_id) WHERE e.experiment = ? AND r.model = ?) \
         AND eval_id IN ({marks})"
    );
    let mut params: Vec<&str> = vec![data.name.as_str(), model];
    params.extend(evals.iter().copied());
    let steps = reg.query_with(
        &format!(
            "SELECT count(*), count(truth), avg(CAST(correct AS DOUBLE)) FROM suit_steps WHERE {chosen}"
        ),
        &params,
    )?;
    let classes = reg.query_with(
        &format!(
            "SELECT truth, count(*) FROM suit_steps WHERE {chosen} AND truth IS NOT NULL \
             GROUP BY truth ORDER BY 2 DESC, 1"
        ),
        &params,
    )?;
    let switches = reg.query_with(
        &format!(
            "SELECT count(*), count(*) FILTER (WHERE NOT detected), median(latency_s), avg(latency_s) \
             FROM suit_switches WHERE {chosen}"
        ),
        &params,
    )?;
    let count = |v: Option<&gaitcast_registry::Value>| {
        v.and_then(|v| v.as_i64().or(v.as_f64().map(|f| f as i64)))
            .map_or(0, |c| c.max(0) as u64)
    };
    let s = steps.rows.first();
    let w = switches.rows.first();
    let scored = count(s.and_then(|r| r.get(1)));
    let majority = classes.rows.first().and_then(|r| {
        let class = r.first()?.as_str()?.to_owned();
        let n = count(r.get(1));
        (scored > 0).then(|| (class, n as f64 / scored as f64))
    });
    Ok(SuitLine {
        model: model.to_owned(),
        steps: count(s.and_then(|r| r.first())),
        scored,
        accuracy: s.and_then(|r| r.get(2)).and_then(|v| v.as_f64()),
        majority,
        switches: count(w.and_then(|r| r.first())),
        missed: count(w.and_then(|r| r.get(1))),
        latency_median_s: w.and_then(|r| r.get(2)).and_then(|v| v.as_f64()),
        latency_mean_s: w.and_then(|r| r.get(3)).and_then(|v| v.as_f64()),
        per_user: Vec::new(),
    })
}

/// The paper's claims, each checked on these numbers.
fn effects(h: &Headline) -> Vec<Effect> {
    let mut out = Vec::new();
    let network = h.window.as_ref().map(|w| w.model.as_str()).or_else(|| {
        h.models
            .iter()
            .find(|m| m.arch != "random-forest")
            .map(|m| m.model.as_str())
    });
    let forest = h.models.iter().find(|m| m.arch == "random-forest");
    // 1. The network beats the forest at k.
    if let (Some(net), Some(rf)) = (network.and_then(|n| h.model(n)), forest) {
        let claim = format!("{} > {} at the current time", net.model, rf.model);
        match (net.mean, rf.mean) {
            (Some(a), Some(b)) => {
                let test = h
                    .tests
                    .iter()
                    .find(|t| t.model == net.model && t.against == rf.model && t.offset == 0);
                let higher = test.map_or(String::new(), |t| {
                    format!(", higher on {} of {} users", t.higher, t.n)
                });
                let significance = match test {
                    Some(t) if t.smallest_p > ALPHA => format!(
                        "; with {} users no exact test can reach p < {ALPHA} (smallest p = {})",
                        t.n,
                        p_text(t.smallest_p)
                    ),
                    Some(t) => t.p.map_or(String::new(), |p| {
                        format!(
                            "; {} test p = {} (Holm {}), n = {}",
                            if t.declared {
                                "declared"
                            } else {
                                "exploratory (not declared before the results)"
                            },
                            p_text(p),
                            p_text(t.p_holm),
                            t.n
                        )
                    }),
                    None => "; no test stated".to_string(),
                };
                // Shown only by a declared test that passes at α.
                let passes = test.is_some_and(|t| t.declared && t.p.is_some() && t.p_holm < ALPHA);
                out.push(Effect {
                    claim,
                    status: match (a > b, passes) {
                        (true, true) => Status::Shown,
                        (true, false) => Status::SameDirection,
                        (false, _) => Status::NotShown,
                    },
                    detail: format!("mean AUROC {a:.3} vs {b:.3}{higher}{significance}"),
                });
            }
            _ => out.push(Effect {
                claim,
                status: Status::CannotTell,
                detail: "a model has no AUROC at k".into(),
            }),
        }
    }
    if let Some(w) = &h.window {
        // 2. The target window's AUROC falls with future offset.
        let claim = format!(
            "{}'s AUROC falls with the future offset (k, {})",
            w.model,
            offsets_text(&w.points)
        );
        let mut curve: Vec<Option<f64>> = vec![w.at_k];
        curve.extend(w.points.iter().map(|p| p.auroc));
        if w.points.is_empty() || curve.iter().any(Option::is_none) {
            out.push(Effect {
                claim,
                status: Status::CannotTell,
                detail: "the curve lacks these offsets".into(),
            });
        } else {
            let c: Vec<f64> = curve.into_iter().flatten().collect();
            out.push(Effect {
                claim,
                status: untested(Some(c.windows(2).all(|p| p[1] < p[0]))),
                detail: format!(
                    "{} (not tested)",
                    c.iter()
                        .map(|v| format!("{v:.3}"))
                        .collect::<Vec<_>>()
                        .join(" → ")
                ),
            });
        }
        // 3. Repeating the estimate at k does worse at every future offset.
        let claim = format!(
            "repeating {}'s estimate at k does worse at {}",
            w.model,
            offsets_text(&w.points)
        );
        let own: Vec<(i32, Option<f64>, Option<f64>)> = w
            .points
            .iter()
            .map(|p| {
                let rep = p
                    .repeats
                    .iter()
                    .find(|(m, _)| *m == w.model)
                    .and_then(|(_, v)| *v);
                (p.offset, p.auroc, rep)
            })
            .collect();
        if own.is_empty() || own.iter().any(|(_, a, r)| a.is_none() || r.is_none()) {
            out.push(Effect {
                claim,
                status: Status::CannotTell,
                detail: "the repeat baseline lacks these offsets".into(),
            });
        } else {
            out.push(Effect {
                claim,
                status: untested(Some(own.iter().all(|(_, a, r)| a > r))),
                detail: format!(
                    "{} (not tested)",
                    own.iter()
                        .map(|(o, a, r)| {
                            format!(
                                "{o:+}: {:.3} vs {:.3}",
                                a.unwrap_or(f64::NAN),
                                r.unwrap_or(f64::NAN)
                            )
                        })
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            });
        }
        // 4. δ lies in the past.
        out.push(match w.delta {
            Some((d, auroc)) => Effect {
                claim: "δ < 0 (the best-estimated offset lies in the past)".into(),
                status: untested(Some(d < 0)),
                detail: format!(
                    "δ = {d:+} samples ({:+.2} s), AUROC {auroc:.3} (not tested)",
                    f64::from(d) / w.rate_hz
                ),
            },
            None => Effect {
                claim: "δ < 0 (the best-estimated offset lies in the past)".into(),
                status: Status::CannotTell,
                detail: "no δ (no AUROC curve over offsets)".into(),
            },
        });
    }
    // 5. The suit pipeline classifies steps well above chance.
    if let Some(s) = &h.suit {
        let claim = "the suit pipeline's step accuracy is well above chance".to_owned();
        match (s.accuracy, &s.majority) {
            (Some(a), Some((class, share))) => out.push(Effect {
                claim,
                status: untested(Some(a > *share && a > 1.0 / 3.0)),
                detail: format!(
                    "{a:.3} over {} steps; chance 0.333, always {class} {share:.3} (not tested)",
                    s.scored
                ),
            }),
            _ => out.push(Effect {
                claim,
                status: Status::CannotTell,
                detail: "no scored step".into(),
            }),
        }
    }
    out
}

impl Headline {
    /// The line of `model`.
    pub fn model(&self, model: &str) -> Option<&ModelLine> {
        self.models.iter().find(|m| m.model == model)
    }

    /// How many effects have `status`.
    pub fn count(&self, status: Status) -> usize {
        self.effects.iter().filter(|e| e.status == status).count()
    }

    /// One sentence on what the effects add up to, with n: how many a declared test shows,
    /// how many point the paper's way untested (or with a test that did not pass), how many
    /// point against it, and how many cannot be told.
    pub fn summary(&self) -> String {
        let n = self.users.len();
        format!(
            "On these {n} users: {} effect(s) shown by a declared test at α = {ALPHA}, {} in the paper's direction without a passing declared test, {} against it, {} that cannot be told.",
            self.count(Status::Shown),
            self.count(Status::SameDirection),
            self.count(Status::NotShown),
            self.count(Status::CannotTell)
        )
    }
}

fn offsets_text(points: &[WindowPoint]) -> String {
    points
        .iter()
        .map(|p| format!("{:+}", p.offset))
        .collect::<Vec<_>>()
        .join("/")
}

/// A p-value: 3 significant digits, scientific below 0.001.
fn p_text(p: f64) -> String {
    if p < 1e-3 {
        format!("{p:.2e}")
    } else {
        format!("{p:.4}")
            .trim_end_matches('0')
            .trim_end_matches('.')
            .to_owned()
    }
}

fn opt(v: Option<f64>) -> String {
    v.map_or("—".into(), |v| format!("{v:.3}"))
}

impl fmt::Display for Headline {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let seeds = match self.seeds.as_slice() {
            [] => String::new(),
            [s] => format!(", seed {s}"),
            s => format!(
                ", seeds {} (each user's seeds averaged)",
                s.iter().map(u64::to_string).collect::<Vec<_>>().join(", ")
            ),
        };
        writeln!(
            f,
            "{} on {}{}: {} held-out users ({}){seeds}",
            self.experiment,
            self.dataset,
            if self.synthetic {
                " (SYNTHETIC: not a result)"
            } else {
                ""
            },
            self.users.len(),
            self.users.join(", ")
        )?;
        writeln!(
            f,
            "\nAUROC at the current time k (macro one-vs-rest), mean over users [95 % logit interval]:"
        )?;
        let width = self.models.iter().map(|m| m.model.len()).max().unwrap_or(0);
        for m in &self.models {
            let ci =
                m.ci.map_or("[—]".to_owned(), |(lo, hi)| format!("[{lo:.3}, {hi:.3}]"));
            let users = m
                .per_user
                .iter()
                .map(|(u, v)| format!("{u} {v:.3}"))
                .collect::<Vec<_>>()
                .join("  ");
            writeln!(
                f,
                "  {:<width$}  {} {ci:<16}  {users}",
                m.model,
                opt(m.mean)
            )?;
        }
        for t in &self.tests {
            let sign = match t.alternative {
                Alternative::Greater => ">",
                Alternative::Less => "<",
                Alternative::TwoSided => "≠",
            };
            let what = if t.metric == "auroc" && t.offset == 0 {
                String::new()
            } else {
                format!(" ({} at {:+})", t.metric, t.offset)
            };
            match (t.statistic, t.p) {
                (Some(w), Some(p)) => {
                    let name = if t.alternative == Alternative::TwoSided {
                        "min(W+, W−)"
                    } else {
                        "W+"
                    };
                    writeln!(
                        f,
                        "{} test {} {sign} {}{what}: Wilcoxon signed-rank over {} users, {name} = {w}, p = {} (Holm over {} stated: {}); {} higher on {} of {}",
                        if t.declared {
                            "declared"
                        } else {
                            "exploratory"
                        },
                        t.model,
                        t.against,
                        t.n,
                        p_text(p),
                        self.tests.len(),
                        p_text(t.p_holm),
                        t.model,
                        t.higher,
                        t.n
                    )?;
                }
                _ => writeln!(
                    f,
                    "{} test {} {sign} {}{what}: not computed ({})",
                    if t.declared {
                        "declared"
                    } else {
                        "exploratory"
                    },
                    t.model,
                    t.against,
                    t.note.as_deref().unwrap_or("no value")
                )?,
            }
            writeln!(f, "  status: {}", t.status)?;
            if t.smallest_p > 0.05 {
                writeln!(
                    f,
                    "  n = {} users: the smallest exact p is {} = {}, so this test cannot reach p < 0.05 whatever the scores",
                    t.n,
                    if t.alternative == Alternative::TwoSided {
                        format!("2/{}", 1u64 << t.n.min(63))
                    } else {
                        format!("1/{}", 1u64 << t.n.min(63))
                    },
                    p_text(t.smallest_p)
                )?;
            }
        }
        if let Some(w) = &self.window {
            match w.delta {
                Some((d, a)) => writeln!(
                    f,
                    "\ntarget window ({}): δ = {d:+} samples ({:+.2} s), AUROC {a:.3} there; {} at k",
                    w.model,
                    f64::from(d) / w.rate_hz,
                    opt(w.at_k)
                )?,
                None => writeln!(f, "\ntarget window ({}): no δ", w.model)?,
            }
            if !w.points.is_empty() {
                let mut rows: Vec<(String, Vec<Option<f64>>)> =
                    vec![(w.model.clone(), w.points.iter().map(|p| p.auroc).collect())];
                let mut repeat_names: Vec<&str> = Vec::new();
                for p in &w.points {
                    for (m, _) in &p.repeats {
                        if !repeat_names.contains(&m.as_str()) {
                            repeat_names.push(m);
                        }
                    }
                }
                for m in repeat_names {
                    rows.push((
                        format!("{m}, estimate at k repeated"),
                        w.points
                            .iter()
                            .map(|p| p.repeats.iter().find(|(r, _)| r == m).and_then(|(_, v)| *v))
                            .collect(),
                    ));
                }
                let width = rows.iter().map(|(n, _)| n.len()).max().unwrap_or(0);
                write!(f, "  {:<width$}", "AUROC at offset")?;
                for p in &w.points {
                    write!(
                        f,
                        "  {:>13}",
                        format!("{:+} ({:+.1} s)", p.offset, f64::from(p.offset) / w.rate_hz)
                    )?;
                }
                writeln!(f)?;
                for (name, values) in rows {
                    write!(f, "  {name:<width$}")?;
                    for v in values {
                        write!(f, "  {:>13}", opt(v))?;
                    }
                    writeln!(f)?;
                }
            }
        }
        if let Some(s) = &self.suit {
            writeln!(
                f,
                "\nsuit pipeline ({} replayed sample by sample on each held-out user): step accuracy {} over {} scored steps (chance 0.333{})",
                s.model,
                opt(s.accuracy),
                s.scored,
                s.majority
                    .as_ref()
                    .map_or(String::new(), |(c, share)| format!(
                        ", always {c} {share:.3}"
                    ))
            )?;
            writeln!(
                f,
                "  mode switches: {}, missed {}; latency to the first step classified as the new mode (at its T2) median {}, mean {}",
                s.switches,
                s.missed,
                s.latency_median_s
                    .map_or("—".into(), |l| format!("{l:+.2} s")),
                s.latency_mean_s
                    .map_or("—".into(), |l| format!("{l:+.2} s"))
            )?;
            if !s.per_user.is_empty() {
                let users = s
                    .per_user
                    .iter()
                    .map(|(u, a, l)| {
                        format!(
                            "{u} {} / {}",
                            opt(*a),
                            l.map_or("—".into(), |l| format!("{l:+.2} s"))
                        )
                    })
                    .collect::<Vec<_>>()
                    .join(", ");
                writeln!(f, "  per user (accuracy / median latency): {users}")?;
            }
        }
        writeln!(
            f,
            "\nfit check: {} of {} trained networks flagged not learned",
            self.not_learned, self.networks_trained
        )?;
        if !self.effects.is_empty() {
            writeln!(f, "\nthe paper's effects in these numbers:")?;
            for e in &self.effects {
                writeln!(f, "  [{}] {}: {}", e.status.mark(), e.claim, e.detail)?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gaitcast_report::{CurvePoint, DeclaredComparison, RunInfo, SuitUserRow, UserScore};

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
                    ..Default::default()
                })
                .collect(),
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
}
