//! The suit replays of an experiment's models, per model and held-out user.

use super::*;

/// A count column of a row, 0 when NULL.
fn tally(r: Row<'_>, i: usize) -> u64 {
    r.count(i).unwrap_or(0)
}

/// When an evaluation was written (`created_at` of its `eval.json`), if it says.
fn eval_created_at(registry: &Path, eval_id: &str) -> Option<String> {
    let path = RegistryLayout::new(registry).suit_eval_json(eval_id);
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(path).ok()?).ok()?;
    json.get("created_at")?.as_str().map(str::to_string)
}

/// An experiment's suit replays: per model and user, per model, user and transition, and the
/// switches' lags per model.
#[derive(Debug, Default)]
pub(super) struct Suit {
    pub(super) users: Vec<SuitUserRow>,
    pub(super) transitions: Vec<SuitTransitionRow>,
    pub(super) lags: Vec<SuitLagRow>,
}

/// The suit evaluations of the experiment's models, per model (its name in `runs`) and held-out
/// user. A model belongs to the experiment when its run is in `experiment_runs` (the views'
/// own `experiment` column is only the run's first experiment). A model evaluated more than
/// once counts with its most recent evaluation (the latest `created_at` of `eval.json`, RFC 3339
/// in UTC so that text order is time order; ties and evaluations without one go to the larger
/// eval id), so a rerun with other pipeline settings replaces the old figures rather than
/// being pooled with them. Several models of one name and user (seeds) are pooled. Empty when
/// none of the experiment's models was evaluated.
pub(super) fn suit(reg: &Registry, experiment: &str) -> Result<Suit, AnalysisError> {
    let pairs = q(
        reg,
        "WITH m AS (SELECT DISTINCT md.model_id, r.model FROM experiment_runs e JOIN models md USING (run_id) \
             JOIN runs r USING (run_id) WHERE e.experiment = ?), \
             ev AS (SELECT model_id, eval_id FROM suit_steps UNION SELECT model_id, eval_id FROM suit_switches) \
             SELECT m.model_id, m.model, ev.eval_id FROM m JOIN ev USING (model_id) ORDER BY 1, 3",
        &[experiment],
    )?;
    // model_id -> (model, eval_id, created_at), the most recent evaluation kept.
    let mut created: BTreeMap<String, Option<String>> = BTreeMap::new();
    let mut pick: BTreeMap<String, (String, String, Option<String>)> = BTreeMap::new();
    for r in pairs.rows.iter().map(|r| Row(r)) {
        let (Some(model_id), Some(model), Some(eval_id)) = (r.text(0), r.text(1), r.text(2)) else {
            continue;
        };
        let at = created
            .entry(eval_id.clone())
            .or_insert_with(|| eval_created_at(reg.root(), &eval_id))
            .clone();
        let newer = pick
            .get(&model_id)
            .is_none_or(|(_, old_id, old_at)| (&at, &eval_id) > (old_at, old_id));
        if newer {
            pick.insert(model_id, (model, eval_id, at));
        }
    }
    if pick.is_empty() {
        return Ok(Suit::default());
    }
    // The chosen (model, evaluation) pairs as a VALUES list of parameters, three per pair.
    let values = vec!["(?, ?, ?)"; pick.len()].join(", ");
    let chosen = format!("(VALUES {values}) AS p(model_id, name, eval_id)");
    let params: Vec<&str> = pick
        .iter()
        .flat_map(|(id, (model, eval_id, _))| [id.as_str(), model.as_str(), eval_id.as_str()])
        .collect();
    let steps = q(
        reg,
        &format!(
            "SELECT p.name, s.\"user\", count(*), count(s.truth), avg(CAST(s.correct AS DOUBLE)), \
             count(DISTINCT s.model_id), min(s.eval_id) FROM suit_steps s JOIN {chosen} USING (model_id, eval_id) \
             GROUP BY ALL ORDER BY 1, 2"
        ),
        &params,
    )?;
    let switches = q(
        reg,
        &format!(
            "SELECT p.name, w.\"user\", count(*), count(*) FILTER (WHERE NOT w.detected), median(w.latency_s), \
             avg(w.latency_s), count(DISTINCT w.model_id), min(w.eval_id) FROM suit_switches w \
             JOIN {chosen} USING (model_id, eval_id) GROUP BY ALL ORDER BY 1, 2"
        ),
        &params,
    )?;
    let mut by_user: BTreeMap<(String, String), SuitUserRow> = BTreeMap::new();
    for r in steps.rows.iter().map(|r| Row(r)) {
        let (Some(model), Some(user)) = (r.text(0), r.text(1)) else {
            continue;
        };
        by_user.insert(
            (model.clone(), user.clone()),
            SuitUserRow {
                model,
                user,
                steps: tally(r, 2),
                scored: tally(r, 3),
                accuracy: r.float(4),
                n_models: tally(r, 5),
                eval_id: r.text(6),
                ..Default::default()
            },
        );
    }
    for r in switches.rows.iter().map(|r| Row(r)) {
        let (Some(model), Some(user)) = (r.text(0), r.text(1)) else {
            continue;
        };
        let row = by_user
            .entry((model.clone(), user.clone()))
            .or_insert_with(|| SuitUserRow {
                model,
                user,
                eval_id: r.text(7),
                ..Default::default()
            });
        row.switches = tally(r, 2);
        row.missed = tally(r, 3);
        row.latency_median_s = r.float(4);
        row.latency_mean_s = r.float(5);
        row.n_models = row.n_models.max(tally(r, 6));
    }
    step_level(reg, &chosen, &params, &mut by_user)?;
    let transitions = transitions(reg, &chosen, &params)?;
    let lags = lag_bins(reg, &chosen, &params)?;
    Ok(Suit {
        users: by_user.into_values().collect(),
        transitions,
        lags,
    })
}

/// Step level into the per-user rows: steady and transition steps, and the switches' lead or
/// lag (NULL columns in evaluations written before steps had a kind: those rows keep zeros and
/// no lag).
fn step_level(
    reg: &Registry,
    chosen: &str,
    params: &[&str],
    by_user: &mut BTreeMap<(String, String), SuitUserRow>,
) -> Result<(), AnalysisError> {
    let kinds = q(
        reg,
        &format!(
            "SELECT p.name, s.\"user\", count(*) FILTER (WHERE s.kind = 'steady'), \
             count(*) FILTER (WHERE s.kind = 'steady' AND s.correct), \
             count(*) FILTER (WHERE s.kind = 'transition'), \
             count(*) FILTER (WHERE s.kind = 'transition' AND s.correct) \
             FROM suit_steps s JOIN {chosen} USING (model_id, eval_id) GROUP BY ALL"
        ),
        params,
    )?;
    for r in kinds.rows.iter().map(|r| Row(r)) {
        let (Some(model), Some(user)) = (r.text(0), r.text(1)) else {
            continue;
        };
        if let Some(row) = by_user.get_mut(&(model, user)) {
            row.steady = tally(r, 2);
            row.steady_correct = tally(r, 3);
            row.transition_steps = tally(r, 4);
            row.transition_correct = tally(r, 5);
        }
    }
    let lags = q(
        reg,
        &format!(
            "SELECT p.name, w.\"user\", count(w.first_step_t2), count(*) FILTER (WHERE w.lag_steps < 0), \
             median(w.lag_steps), median(w.lag_s) \
             FROM suit_switches w JOIN {chosen} USING (model_id, eval_id) GROUP BY ALL"
        ),
        params,
    )?;
    for r in lags.rows.iter().map(|r| Row(r)) {
        let (Some(model), Some(user)) = (r.text(0), r.text(1)) else {
            continue;
        };
        if let Some(row) = by_user.get_mut(&(model, user)) {
            row.with_first_step = tally(r, 2);
            row.before = tally(r, 3);
            row.lag_median_steps = r.float(4);
            row.lag_median_s = r.float(5);
        }
    }
    Ok(())
}

/// Per model, user and transition: its transition steps, and its switches.
fn transitions(
    reg: &Registry,
    chosen: &str,
    params: &[&str],
) -> Result<Vec<SuitTransitionRow>, AnalysisError> {
    let mut transitions: BTreeMap<(String, String, String), SuitTransitionRow> = BTreeMap::new();
    let steps_by = q(
        reg,
        &format!(
            "SELECT p.name, s.\"user\", s.transition, count(*), count(*) FILTER (WHERE s.correct) \
             FROM suit_steps s JOIN {chosen} USING (model_id, eval_id) \
             WHERE s.transition IS NOT NULL GROUP BY ALL"
        ),
        params,
    )?;
    for r in steps_by.rows.iter().map(|r| Row(r)) {
        let (Some(model), Some(user), Some(transition)) = (r.text(0), r.text(1), r.text(2)) else {
            continue;
        };
        let row = transition_row(&mut transitions, model, user, transition);
        row.steps = tally(r, 3);
        row.correct = tally(r, 4);
    }
    let switches_by = q(
        reg,
        &format!(
            "SELECT p.name, w.\"user\", w.\"from\" || '>' || w.\"to\", count(*), \
             count(*) FILTER (WHERE w.lag_steps < 0), median(w.lag_steps), median(w.lag_s) \
             FROM suit_switches w JOIN {chosen} USING (model_id, eval_id) \
             WHERE w.first_step_t2 IS NOT NULL GROUP BY ALL"
        ),
        params,
    )?;
    for r in switches_by.rows.iter().map(|r| Row(r)) {
        let (Some(model), Some(user), Some(transition)) = (r.text(0), r.text(1), r.text(2)) else {
            continue;
        };
        let row = transition_row(&mut transitions, model, user, transition);
        row.switches = tally(r, 3);
        row.before = tally(r, 4);
        row.lag_median_steps = r.float(5);
        row.lag_median_s = r.float(6);
    }
    Ok(transitions.into_values().collect())
}

/// The lag distribution per model, in steps (clamped to -2 ..= 3), over the evaluations that
/// have step kinds.
fn lag_bins(
    reg: &Registry,
    chosen: &str,
    params: &[&str],
) -> Result<Vec<SuitLagRow>, AnalysisError> {
    let bins = q(
        reg,
        &format!(
            "SELECT p.name, CASE WHEN NOT w.detected THEN 'missed' \
             WHEN w.lag_steps IS NULL THEN 'no first step' \
             ELSE CAST(greatest(-2, least(3, w.lag_steps)) AS VARCHAR) END AS bin, \
             count(*), median(w.lag_s) FROM suit_switches w JOIN {chosen} USING (model_id, eval_id) \
             WHERE EXISTS (SELECT 1 FROM suit_switches x WHERE x.eval_id = w.eval_id \
             AND x.first_step_t2 IS NOT NULL) \
             GROUP BY ALL ORDER BY 1, 2"
        ),
        params,
    )?;
    Ok(bins
        .rows
        .iter()
        .map(|r| Row(r))
        .filter_map(|r| {
            Some(SuitLagRow {
                model: r.text(0)?,
                bin: r.text(1)?,
                switches: tally(r, 2),
                lag_median_s: r.float(3),
            })
        })
        .collect())
}

fn transition_row(
    rows: &mut BTreeMap<(String, String, String), SuitTransitionRow>,
    model: String,
    user: String,
    transition: String,
) -> &mut SuitTransitionRow {
    rows.entry((model.clone(), user.clone(), transition.clone()))
        .or_insert_with(|| SuitTransitionRow {
            model,
            user,
            transition,
            ..Default::default()
        })
}
