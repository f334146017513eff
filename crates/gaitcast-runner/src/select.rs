//! Recipe selection inside an outer fold's training users (`select:`,
//! [`gaitcast_spec::select`]): every candidate is trained on each inner fold's training users
//! and scored on its test users; the best mean macro AUROC at k wins (the first listed on a
//! tie). Only the outer fold's training users are read: the outer test users are in no inner
//! fold (test `selection_never_reads_the_outer_test_user`). Inner trainings keep no checkpoint:
//! an interrupted selection starts its inner trainings again.

use gaitcast_data::folds::{k_fold_by_user, users_of};
use gaitcast_spec::RunPlan;
use gaitcast_spec::select::Selection;

use crate::error::RunnerError;
use crate::evaluate::macro_auroc_at_k;
use crate::execute::{FitInput, RunData, fit, of_users};
use crate::progress::RunEvent;
use crate::results::SelectionRow;

/// Chooses among `s.candidates` inside `train_users`; the chosen index and every inner score.
pub(crate) fn choose(
    plan: &RunPlan,
    s: &Selection,
    data: &RunData<'_>,
    train_users: &[String],
    progress: &mut dyn FnMut(RunEvent<'_>),
) -> Result<(usize, Vec<SelectionRow>), RunnerError> {
    let keys: Vec<_> = users_of(data.dataset, data.seqs)
        .into_iter()
        .filter(|u| train_users.iter().any(|t| t == u.user.as_str()))
        .collect();
    if keys.len() < s.inner_folds {
        return Err(RunnerError::Plan(format!(
            "select: {} inner folds need at least as many training users, this fold has {}",
            s.inner_folds,
            keys.len()
        )));
    }
    let folds = k_fold_by_user(&keys, s.inner_folds, s.seed)?;
    let names = |v: &[gaitcast_data::folds::UserKey]| {
        v.iter().map(|u| u.user.to_string()).collect::<Vec<_>>()
    };
    let mut rows = Vec::new();
    let mut means = Vec::new();
    for (ci, candidate) in s.candidates.iter().enumerate() {
        let recipe = gaitcast_spec::plan::canonical_string(&candidate.to_json());
        let mut values = Vec::new();
        for (fi, f) in folds.iter().enumerate() {
            let what = format!(
                "select: candidate {} of {}, inner fold {} of {}",
                ci + 1,
                s.candidates.len(),
                fi + 1,
                folds.len()
            );
            progress(RunEvent::Notice(&what));
            let input = FitInput {
                dataset: data.dataset,
                features: &plan.dataset.features,
                target_half: plan.window.target_half,
                seed: plan.seed,
                train: of_users(data.seqs, &names(&f.train)),
                validation: None,
                checkpoints: None,
                pause_after: None,
            };
            let (fitted, _) = fit(candidate, &input, progress)?;
            for user in names(&f.test) {
                let seqs = of_users(data.seqs, std::slice::from_ref(&user));
                let auroc = macro_auroc_at_k(
                    &fitted,
                    data.dataset,
                    &user,
                    &seqs,
                    data.eval_start,
                    plan.window.target_half,
                )?;
                values.extend(auroc);
                rows.push(SelectionRow {
                    candidate: ci as i32,
                    recipe: recipe.clone(),
                    inner_fold: fi as i32,
                    user,
                    auroc,
                    chosen: false,
                });
            }
        }
        means.push((!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64));
    }
    // The best mean; the first listed on a tie; a candidate that scored nobody never wins.
    let mut chosen = None;
    for (i, m) in means.iter().enumerate() {
        if let Some(m) = m
            && chosen.is_none_or(|(_, best)| *m > best)
        {
            chosen = Some((i, *m));
        }
    }
    let Some((chosen, _)) = chosen else {
        return Err(RunnerError::Plan(
            "select: no candidate scored any inner test user".into(),
        ));
    };
    for r in &mut rows {
        r.chosen = r.candidate == chosen as i32;
    }
    Ok((chosen, rows))
}
