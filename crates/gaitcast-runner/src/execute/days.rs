//! The self-labelling days (paper Algorithm 1): one arm's chain of days for one new user,
//! the labels each day adds, the trainings shared between runs.
use super::*;

/// The cells as `pseudo_labels` rows: truth and label by class name, `none` for no walking
/// label and for no label.
pub(crate) fn label_rows(
    cells: &LabelCells,
    user: &str,
    arm: &str,
    ordering: usize,
    day: usize,
) -> Vec<PseudoLabelRow> {
    let mut out = Vec::with_capacity(16);
    for (t, row) in cells.0.iter().enumerate() {
        for (l, &count) in row.iter().enumerate() {
            out.push(PseudoLabelRow {
                user: user.to_string(),
                arm: arm.to_string(),
                ordering: ordering as i32,
                day: day as i32,
                truth: LabelCells::NAMES[t].to_string(),
                label: LabelCells::NAMES[l].to_string(),
                count,
            });
        }
    }
    out
}

/// What one arm added for one sequence: the labels, and how they compare with the truth.
pub(crate) struct DayLabels {
    pub labels: Vec<Label>,
    pub cells: LabelCells,
}

/// The labels a day adds for `est.seq`, by arm: the truth (walking-labelled samples only), or
/// the estimates `est` of the model that tested it at δ (every step `k` labels sample `k + δ`,
/// so the last |δ| samples stay unlabelled), optionally only where the estimate is confident
/// (`thresholded`) or only where the truth has a walking label (`self-label-walking`).
pub(crate) fn day_labels(
    est: &Estimates<'_>,
    arm: &Arm,
    delta: i64,
) -> Result<DayLabels, RunnerError> {
    let seq = est.seq;
    let index = |l: &Label| match l {
        Label::Class(c) => c.index(),
        Label::Excluded => 3,
    };
    let tally = |labels: Vec<Label>| {
        let mut cells = LabelCells::default();
        for (l, truth) in labels.iter().zip(&seq.labels) {
            cells.0[index(truth)][index(l)] += 1;
        }
        DayLabels { labels, cells }
    };
    let (threshold, walking_only) = match arm {
        Arm::GroundTruth => return Ok(tally(seq.labels.clone())),
        Arm::Unlabelled => return Ok(tally(vec![Label::Excluded; seq.len()])),
        Arm::SelfLabel { .. } => (None, false),
        Arm::SelfLabelWalking { .. } => (None, true),
        Arm::Thresholded { threshold, .. } => (Some(*threshold), false),
    };
    let (w, shift) = match est.index_of(delta as i32) {
        Some(w) => (w, delta),
        None => (est.index_of(0).unwrap_or(0), 0),
    };
    let mut labels = vec![Label::Excluded; seq.len()];
    for k in 0..seq.len() {
        let s = k as i64 + shift;
        if s < 0 || s >= seq.len() as i64 {
            continue;
        }
        if walking_only && seq.labels[s as usize] == Label::Excluded {
            continue;
        }
        let p = est.at(k, w);
        let best = gaitcast_eval::argmax(p)?;
        if threshold.is_some_and(|th| (p[best] as f64) < th) {
            continue;
        }
        if let Some(c) = gaitcast_data::Class::from_index(best) {
            labels[s as usize] = Label::Class(c);
        }
    }
    Ok(tally(labels))
}

/// δ chosen by the day-0 model on its validation sequences, which belong to the training users
/// only: per validation user the macro AUROC at every offset the model estimates, averaged over
/// users, and the best offset of that curve ([`gaitcast_eval::select_delta`], the rule of
/// `Registry::delta`). The new user's data is not read. A model that estimates only the
/// current step gives 0.
pub(crate) fn day0_validation_delta(
    day0: &Predictor,
    validation: &[&Sequence],
    start: usize,
) -> Result<i64, RunnerError> {
    let half = day0.target_window().len().saturating_sub(1) / 2;
    if half == 0 {
        return Ok(0);
    }
    if validation.is_empty() {
        return Err(RunnerError::Plan(
            "delta: day0-validation needs the day-0 model's validation sequences: give the model a validation rule (validation: { share: … } or { users: … })".into(),
        ));
    }
    let mut by_user: std::collections::BTreeMap<&str, Vec<&Sequence>> = Default::default();
    for s in validation {
        by_user.entry(s.user.as_str()).or_default().push(s);
    }
    let h = half as i32;
    let offsets: Vec<i32> = (-h..=h).collect();
    let mut sums = vec![(0.0f64, 0usize); offsets.len()];
    for seqs in by_user.values() {
        let est: Vec<Estimates<'_>> = seqs
            .iter()
            .map(|s| Estimates::of(day0, s))
            .collect::<Result<_, _>>()?;
        for (i, &o) in offsets.iter().enumerate() {
            if let Some(v) = crate::evaluate::macro_auroc_at(&est, start, o) {
                sums[i].0 += v;
                sums[i].1 += 1;
            }
        }
    }
    let curve: Vec<Option<f64>> = sums
        .iter()
        .map(|(s, n)| (*n > 0).then(|| s / *n as f64))
        .collect();
    let d = gaitcast_eval::select_delta(&offsets, &curve)
        .map_err(|e| RunnerError::Plan(format!("delta from the day-0 validation: {e}")))?;
    Ok(i64::from(d.offset))
}

/// A day of a self-labelling run from the shared store: loaded, or fitted (`fit`, on the
/// inputs [`self_labelling`] set up for the day, which `training` names) and shared.
pub(crate) fn shared_day(
    store: &Day0Store,
    training: &DayTraining,
    days: usize,
    progress: &mut dyn FnMut(RunEvent<'_>),
    fit: impl FnOnce(&mut dyn FnMut(RunEvent<'_>)) -> Result<Fitted, RunnerError>,
) -> Result<Fitted, RunnerError> {
    let day = training.day;
    let (fitted, source) = store.obtain_day(
        training,
        progress,
        |p, what| p(RunEvent::Day { day, days, what }),
        // A closure, not `fit` itself: it gives the progress borrow its own lifetime.
        |p| fit(p),
    )?;
    if source == Source::Reused {
        progress(RunEvent::Day {
            day,
            days,
            what: &format!(
                "reusing the shared day-{day} model {} (trained by an earlier run)",
                training.key
            ),
        });
    }
    Ok(fitted)
}

/// One self-labelling run's protocol, from its plan.
pub(crate) struct DaysRun<'p> {
    /// The new user is a user of the test dataset (`data.test`); day 0 trains on all of
    /// `data.seqs`.
    pub(crate) external: bool,
    pub(crate) new_user: &'p str,
    pub(crate) days: usize,
    /// The new user's groups of sequence ids, in the rule's order.
    pub(crate) groups: &'p [Vec<String>],
    pub(crate) ordering: usize,
    pub(crate) arm: &'p Arm,
    pub(crate) update: &'p Update,
}

/// One arm's chain of days for one new user (paper Algorithm 1): each day trains (or fine-tunes
/// the day before's model) on the other users and the new user's sequences labelled so far,
/// scores the day's sequences, and labels them for the next day.
pub(crate) fn self_labelling(
    plan: &RunPlan,
    data: &RunData<'_>,
    run: &DaysRun<'_>,
    day0: Option<&Day0Store>,
    checkpoints: Option<&Path>,
    progress: &mut dyn FnMut(RunEvent<'_>),
) -> Result<(RunResults, Predictor), RunnerError> {
    let DaysRun {
        new_user,
        days,
        ordering,
        arm,
        update,
        ..
    } = *run;
    let (others, tested) = day_inputs(data, run)?;
    let arm_name = arm.kind().name();
    // Early stopping validates on the other users only, by the model's rule, drawn once: the
    // same validation sequences (and so the same training data of the other users) every day,
    // and the new user's sequences always train.
    let others_split = match plan.spec.training() {
        Some(t) => Some(validation_split(t, data.dataset, &others, plan.seed)?),
        None => None,
    };
    // The key of every day's training (the same groups, the same labels as `day_labels`),
    // when a store shares them.
    let shared = day0.and_then(|store| store.trainings(plan, data.dataset));
    if shared.as_ref().is_some_and(|t| t.len() != days) {
        return Err(RunnerError::Plan(format!(
            "planned {days} days, keyed {}",
            shared.as_ref().map_or(0, Vec::len)
        )));
    }
    let mut added: Vec<Sequence> = Vec::new();
    let mut results = RunResults::default();
    let mut last: Option<Predictor> = None;
    // δ of the labelling arms: fixed, or chosen by the day-0 model once it exists.
    let mut delta: Option<i64> = match arm.delta() {
        Some(DeltaRule::Offset(o)) => Some(o),
        _ => None,
    };
    // What the labels added for day d were, measured when day d − 1 made them.
    let mut quality: Option<LabelCells> = None;
    for day in 0..days {
        // Day 0 trains from scratch on the other users; with fine-tuning, every later day
        // continues from the previous day's model (its weights and normalisation).
        let from = fine_tune_from(update, last.as_ref());
        progress(RunEvent::Day {
            day,
            days,
            what: &format!(
                "{} on {} sequences of other users and {} of {new_user}",
                if from.is_some() {
                    "fine-tuning the previous day's model"
                } else {
                    "training"
                },
                others.len(),
                added.len()
            ),
        });
        let mut train = others.clone();
        train.extend(added.iter());
        let validation = others_split.as_ref().map(|(fit, val)| {
            let mut fit = fit.clone();
            fit.extend(added.iter());
            (fit, val.clone())
        });
        let input = FitInput {
            dataset: data.dataset,
            features: &plan.dataset.features,
            target_half: plan.window.target_half,
            seed: plan.seed,
            train,
            validation,
            checkpoints,
            pause_after: None,
        };
        // Day 0 reads neither the arm nor the ordering: one model for all of them; a later day
        // is shared with every run that adds the same sequences with the same labels.
        let (fitted, log) = match (&shared, day0) {
            (Some(trainings), Some(store)) => {
                shared_day(store, &trainings[day], days, progress, |p| {
                    fit_from(&plan.spec, &input, from, p)
                })?
            }
            _ => fit_from(&plan.spec, &input, from, progress)?,
        };
        if day == 0 && arm.delta() == Some(DeltaRule::Day0Validation) {
            let val: &[&Sequence] = others_split.as_ref().map_or(&[][..], |(_, v)| v.as_slice());
            delta = Some(chosen_delta(&fitted, val, data.eval_start, days, progress)?);
        }
        results.fits.push(fit_row(day as i32, &fitted, &log));
        // Epochs of day d are numbered d·1000 + e, so one log holds every day (e = 0: the
        // starting weights of a fine-tune).
        results.train_log.extend(log.into_iter().map(|mut r| {
            r.epoch += (day * 1000) as i32;
            r
        }));
        let test = &tested[day];
        let est: Vec<Estimates<'_>> = test
            .iter()
            .map(|s| Estimates::of(&fitted, s))
            .collect::<Result<_, _>>()?;
        let (auroc, n, n_classes) = auroc_at_zero(&est, data.eval_start);
        let q = quality.take();
        results.days.push(DayRow {
            user: new_user.to_string(),
            arm: arm_name.to_string(),
            ordering: ordering as i32,
            day: day as i32,
            added_sequences: added.len() as i32,
            pseudo_label_accuracy: q.and_then(|q| q.accuracy()),
            pseudo_label_coverage: q.map(|q| q.coverage()),
            auroc,
            n,
            n_classes,
            delta: arm.delta().and(delta).map(|d| d as i32),
            pseudo_label_without_truth: q.and_then(|q| q.without_truth()),
            sequences: Some(
                test.iter()
                    .map(|s| s.id.as_str())
                    .collect::<Vec<_>>()
                    .join(","),
            ),
        });
        if let Some(q) = q {
            results
                .pseudo_labels
                .extend(label_rows(&q, new_user, arm_name, ordering, day));
        }
        // Today's test sequences join tomorrow's training set, labelled from the estimates that
        // scored them (no later day: nothing to label).
        if day + 1 < days {
            let (labelled, cells) = labelled_for_tomorrow(&est, arm, delta.unwrap_or(0))?;
            added.extend(labelled);
            quality = Some(cells);
        }
        last = Some(fitted);
    }
    let fitted = last
        .ok_or_else(|| RunnerError::Plan("a self-labelling run needs at least one day".into()))?;
    Ok((results, fitted))
}

/// The other users' sequences (every day trains on them; the whole dataset for a new user of
/// the test dataset) and the new user's sequences of each day, in the ordering's order.
#[allow(clippy::type_complexity)]
fn day_inputs<'a>(
    data: &RunData<'a>,
    run: &DaysRun<'_>,
) -> Result<(Vec<&'a Sequence>, Vec<Vec<&'a Sequence>>), RunnerError> {
    let DaysRun {
        external,
        new_user,
        days,
        groups,
        ordering,
        ..
    } = *run;
    // The other users: the whole dataset for a new user of the test dataset.
    let others: Vec<&Sequence> = data
        .seqs
        .iter()
        .filter(|s| external || s.user.as_str() != new_user)
        .collect();
    let (mine_dataset, mine_seqs): (&str, &[Sequence]) = match (external, data.test) {
        (false, _) => (data.dataset, data.seqs),
        (true, Some(test)) => test,
        (true, None) => {
            return Err(RunnerError::Plan(
                "new-users-from: test-dataset, but the run has no test dataset".into(),
            ));
        }
    };
    if groups.len() < days {
        return Err(RunnerError::Plan(format!(
            "user {new_user} has {} day groups: {days} days need {days}",
            groups.len()
        )));
    }
    let find = |id: &str| -> Result<&Sequence, RunnerError> {
        mine_seqs
            .iter()
            .find(|s| s.user.as_str() == new_user && s.id == id)
            .ok_or_else(|| {
                RunnerError::Plan(format!(
                    "the plan names sequence {id} of user {new_user}, which dataset {mine_dataset} does not hold"
                ))
            })
    };
    // Ordering i: the i-th permutation of the user's `days` groups.
    let order = permutation(days, ordering);
    let mut tested: Vec<Vec<&Sequence>> = Vec::with_capacity(days);
    for &g in &order {
        tested.push(
            groups[g]
                .iter()
                .map(|id| find(id))
                .collect::<Result<_, _>>()?,
        );
    }
    Ok((others, tested))
}

/// With fine-tuning, a later day continues from the previous day's model (its weights and
/// normalisation); day 0, and every day without fine-tuning, trains from scratch.
fn fine_tune_from<'p>(update: &Update, last: Option<&'p Predictor>) -> Option<FineTune<'p>> {
    match (update, last) {
        (
            Update::FineTune {
                epochs,
                lr,
                keep_last,
            },
            Some(previous),
        ) => Some(FineTune {
            start: previous,
            epochs: *epochs,
            lr: *lr,
            keep_last: *keep_last,
        }),
        _ => None,
    }
}

/// δ chosen by the day-0 model's validation on the training users, said as a day event.
fn chosen_delta(
    fitted: &Predictor,
    val: &[&Sequence],
    eval_start: usize,
    days: usize,
    progress: &mut dyn FnMut(RunEvent<'_>),
) -> Result<i64, RunnerError> {
    let d = day0_validation_delta(fitted, val, eval_start)?;
    progress(RunEvent::Day {
        day: 0,
        days,
        what: &format!(
            "δ = {d} from the day-0 model's validation on {} sequences of the training users",
            val.len()
        ),
    });
    Ok(d)
}

/// Today's test sequences, labelled from the estimates that scored them, for tomorrow's
/// training set, and what those labels were against the truth.
fn labelled_for_tomorrow(
    est: &[Estimates<'_>],
    arm: &Arm,
    delta: i64,
) -> Result<(Vec<Sequence>, LabelCells), RunnerError> {
    let mut cells = LabelCells::default();
    let mut labelled = Vec::with_capacity(est.len());
    for e in est {
        let made = day_labels(e, arm, delta)?;
        cells.add(&made.cells);
        labelled.push(Sequence {
            labels: made.labels,
            ..e.seq.clone()
        });
    }
    Ok((labelled, cells))
}
