//! The suit replay at step level in the headline: steady and transition steps, the share of
//! switches recognised before their first new-mode step, the lag, per transition; means over
//! users with 95 % intervals.

use gaitcast_report::ExperimentData;

/// A mean over users with its 95 % interval (logit for shares, Student-t for lags) and how
/// many users it averages.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OverUsers {
    pub mean: f64,
    /// `None` with one user.
    pub ci: Option<(f64, f64)>,
    pub users: usize,
}

impl OverUsers {
    /// The mean and its interval: [`gaitcast_eval::share_mean_ci`] for a share
    /// (`proportion`), Student-t otherwise.
    fn of(values: &[f64], proportion: bool) -> Option<Self> {
        let values: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
        if values.is_empty() {
            return None;
        }
        let ci = if proportion {
            gaitcast_eval::share_mean_ci(&values, 0.95)
        } else {
            gaitcast_eval::mean_ci(&values, 0.95)
        };
        Some(OverUsers {
            mean: values.iter().sum::<f64>() / values.len() as f64,
            ci: ci.ok().map(|c| (c.lower, c.upper)),
            users: values.len(),
        })
    }
}

/// The suit replay at step level (`gaitcast_suit::eval`'s steady and transition steps).
#[derive(Debug, Clone, PartialEq)]
pub struct StepLevelLine {
    pub steady_steps: u64,
    pub transition_steps: u64,
    pub steady: Option<OverUsers>,
    pub transition: Option<OverUsers>,
    /// The share of switches recognised before their first new-mode step.
    pub before: Option<OverUsers>,
    /// Each user's median lag against the first new-mode step, steps and seconds.
    pub lag_steps: Option<OverUsers>,
    pub lag_s: Option<OverUsers>,
    /// Per transition (`LG>SA`): its steps' accuracy and its switches' share recognised
    /// before, over the users who made it.
    pub transitions: Vec<(String, Option<OverUsers>, Option<OverUsers>)>,
}

/// The step-level line of `model` from the experiment's suit rows.
pub(super) fn step_level_line(data: &ExperimentData, model: &str) -> Option<StepLevelLine> {
    let rows: Vec<&gaitcast_report::SuitUserRow> = data
        .suit
        .iter()
        .filter(|r| r.model == model && r.steady + r.transition_steps > 0)
        .collect();
    if rows.is_empty() {
        return None;
    }
    let share = |k: u64, n: u64| if n > 0 { k as f64 / n as f64 } else { f64::NAN };
    let of = |f: &dyn Fn(&gaitcast_report::SuitUserRow) -> f64, proportion| {
        let values: Vec<f64> = rows.iter().map(|r| f(r)).collect();
        OverUsers::of(&values, proportion)
    };
    let mut names: Vec<&str> = data
        .suit_transitions
        .iter()
        .filter(|t| t.model == model)
        .map(|t| t.transition.as_str())
        .collect();
    names.sort_by_key(|n| transition_order(n));
    names.dedup();
    let transitions = names
        .into_iter()
        .map(|name| {
            let of: Vec<&gaitcast_report::SuitTransitionRow> = data
                .suit_transitions
                .iter()
                .filter(|t| t.model == model && t.transition == name)
                .collect();
            let acc: Vec<f64> = of.iter().map(|t| share(t.correct, t.steps)).collect();
            let before: Vec<f64> = of.iter().map(|t| share(t.before, t.switches)).collect();
            (
                name.to_owned(),
                OverUsers::of(&acc, true),
                OverUsers::of(&before, true),
            )
        })
        .collect();
    Some(StepLevelLine {
        steady_steps: rows.iter().map(|r| r.steady).sum(),
        transition_steps: rows.iter().map(|r| r.transition_steps).sum(),
        steady: of(&|r| share(r.steady_correct, r.steady), true),
        transition: of(&|r| share(r.transition_correct, r.transition_steps), true),
        before: of(&|r| share(r.before, r.with_first_step), true),
        lag_steps: of(&|r| r.lag_median_steps.unwrap_or(f64::NAN), false),
        lag_s: of(&|r| r.lag_median_s.unwrap_or(f64::NAN), false),
        transitions,
    })
}

/// A transition's place in [`gaitcast_report::TRANSITION_ORDER`] (an unknown name last).
fn transition_order(name: &str) -> usize {
    gaitcast_report::TRANSITION_ORDER
        .iter()
        .position(|t| *t == name)
        .unwrap_or(usize::MAX)
}
