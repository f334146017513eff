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
use std::path::Path;

use gaitcast_eval::{Alternative, declared_test, holm_declared};
use gaitcast_registry::Registry;
use gaitcast_report::{CurveKind, ExperimentData};

use crate::error::AnalysisError;

/// The registry query the quickstart prints and runs after its headline, as an example of
/// plain SQL over the views: per experiment and model, the users scored and the mean macro
/// AUROC at the current time.
pub const MODELS_AT_K_SQL: &str = "SELECT experiment, model, count(DISTINCT \"user\") AS users, \
    round(avg(value), 3) AS mean_auroc_at_0 FROM experiment_metrics WHERE metric = 'auroc' AND \
    class = 'macro' AND \"offset\" = 0 GROUP BY experiment, model ORDER BY experiment, model";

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
    /// Steady and transition steps, means over users; `None` when the evaluations predate
    /// step kinds.
    pub step_level: Option<StepLevelLine>,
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
            s.step_level = step_level_line(data, &s.model);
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
        step_level: None,
    })
}

/// The paper's claims, each checked on these numbers.
fn effects(h: &Headline) -> Vec<Effect> {
    let mut out = Vec::new();
    network_beats_forest(h, &mut out);
    if let Some(w) = &h.window {
        window_effects(w, &mut out);
    }
    if let Some(s) = &h.suit {
        suit_above_chance(s, &mut out);
    }
    out
}

/// 1. The network beats the forest at k: shown only by a declared test that passes at α.
fn network_beats_forest(h: &Headline, out: &mut Vec<Effect>) {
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
}

/// 2.–4. Over the target window: the AUROC falls with the future offset, repeating the
/// estimate at k does worse, δ lies in the past.
fn window_effects(w: &WindowLine, out: &mut Vec<Effect>) {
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

/// 5. The suit pipeline classifies steps well above chance.
fn suit_above_chance(s: &SuitLine, out: &mut Vec<Effect>) {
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

mod step_level;
mod text;

use step_level::step_level_line;
pub use step_level::{OverUsers, StepLevelLine};

#[cfg(test)]
mod tests;
