//! Executing one planned run: fit the model on the fold's training users, estimate on the test
//! users, score; or, for the self-labelling days, the whole chain of days of one arm.
//!
//! Models are fitted and used only through [`Predictor`] (gaitcast-models): this module maps a
//! [`ModelSpec`] onto the models crate's configurations, and never touches a model's internals
//! (window features, normalisation, files).

use std::path::Path;

use crate::day0::{Day0Store, DayTraining, Fitted, Source};
use crate::error::RunnerError;
use crate::evaluate::{Estimates, auroc_at_zero, score_user};
use crate::progress::{EpochProgress, RunEvent};
use crate::results::{DayRow, FitRow, PredictionRow, PseudoLabelRow, RunResults, TrainLogRow};
use gaitcast_data::folds::{UserKey, k_fold_by_user, users_of};
use gaitcast_data::{Label, Sequence};
use gaitcast_eval::LabelCells;
use gaitcast_models::forest::ForestParams;
use gaitcast_models::{
    Architecture, AugmentConfig, Checkpoints, ForestModel, LEARNED_VAL_AUROC, Predictor, TcnConfig,
    TrainConfig, TrainKernel, TrainOutcome, TransformerConfig, split_validation,
    split_validation_share,
};
use gaitcast_spec::{
    Arm, DeltaRule, FoldSpec, ModelSpec, RunPlan, RunProtocol, SequenceSelection, Training, Update,
    Validation, WindowStat,
};

fn train_config(t: &Training, seed: u64, base: TrainConfig) -> TrainConfig {
    let cfg = base
        .with_max_epochs(t.epochs)
        .with_lr(t.lr)
        .with_weight_decay(t.weight_decay)
        .with_batch_size(t.batch)
        .with_seed(seed)
        .with_augment(
            AugmentConfig::new()
                .with_angle_offset_deg(t.augment.offset_deg)
                .with_gain(t.augment.gain),
        )
        .with_max_steps_per_epoch(t.max_steps_per_epoch)
        .with_crop_len(t.crop)
        .with_grad_clip_norm(t.grad_clip)
        .with_min_delta(t.min_delta)
        .with_min_epochs(t.min_epochs)
        .with_val_loss_per_user(t.validation.loss_per_user())
        .with_validation_rule(t.validation.describe());
    cfg.with_patience(t.patience)
}

/// Everything a fit needs besides the model spec.
pub struct FitInput<'a> {
    pub dataset: &'a str,
    pub features: &'a [String],
    pub target_half: usize,
    pub seed: u64,
    pub train: Vec<&'a Sequence>,
    /// A (fit, validation) split decided by the caller, overriding the spec's rule applied to
    /// `train` (the self-labelling days keep one split of the other users for every day).
    pub validation: Option<(Vec<&'a Sequence>, Vec<&'a Sequence>)>,
    /// The folder of the run's training checkpoints ([`gaitcast_models::Checkpoints`]): a
    /// network's training writes its state there after every epoch and continues from it
    /// after an interruption. `None`: no checkpoints.
    pub checkpoints: Option<&'a Path>,
    /// Stop a network's training after this epoch, to be continued from its checkpoint
    /// ([`gaitcast_models::Training::pause_after`]: successive halving's rungs). `None`: train
    /// to the end.
    pub pause_after: Option<usize>,
}

/// The (fit, validation) split of `train` by a network's validation rule.
pub fn validation_split<'a>(
    training: &Training,
    dataset: &str,
    train: &[&'a Sequence],
    seed: u64,
) -> Result<(Vec<&'a Sequence>, Vec<&'a Sequence>), RunnerError> {
    Ok(match training.validation {
        Validation::None => (train.to_vec(), Vec::new()),
        Validation::Users(n) => split_validation(dataset, train, n, seed)?,
        Validation::Share(share) => split_validation_share(train, share, seed)?,
    })
}

/// Fits `spec` on `input.train`; returns the model and its training log.
pub fn fit(
    spec: &ModelSpec,
    input: &FitInput<'_>,
    progress: &mut dyn FnMut(RunEvent<'_>),
) -> Result<(Predictor, Vec<TrainLogRow>), RunnerError> {
    fit_from(spec, input, None, progress)
}

/// The spec's training kernel as the models crate names it.
fn train_kernel(k: gaitcast_spec::model::TrainKernel) -> TrainKernel {
    match k {
        gaitcast_spec::model::TrainKernel::Fused => TrainKernel::Fused,
        gaitcast_spec::model::TrainKernel::Burn => TrainKernel::Burn,
    }
}

/// The spec's features per split as the forest names them.
fn max_features(m: gaitcast_spec::MaxFeatures) -> gaitcast_models::forest::MaxFeatures {
    use gaitcast_models::forest::MaxFeatures as F;
    match m {
        gaitcast_spec::MaxFeatures::Sqrt => F::Sqrt,
        gaitcast_spec::MaxFeatures::Log2 => F::Log2,
        gaitcast_spec::MaxFeatures::All => F::All,
        gaitcast_spec::MaxFeatures::Count(k) => F::Count(k),
    }
}

/// How to continue from a fitted network: at most `epochs` epochs at learning rate `lr`; with
/// `keep_last`, exactly `epochs` epochs, keeping the last weights (no validation split).
#[derive(Clone, Copy)]
pub struct FineTune<'a> {
    pub start: &'a Predictor,
    pub epochs: usize,
    pub lr: f64,
    pub keep_last: bool,
}

/// [`fit`], or with `from` a fine-tune of `from.start` (a network of `spec`'s architecture):
/// its weights and input normalisation, `spec`'s other training settings with `from`'s epochs
/// and learning rate, fresh optimiser state. The log then starts with a row for the starting
/// weights (epoch 0, training loss NaN, their validation loss) when there is a validation
/// split.
pub fn fit_from(
    spec: &ModelSpec,
    input: &FitInput<'_>,
    from: Option<FineTune<'_>>,
    progress: &mut dyn FnMut(RunEvent<'_>),
) -> Result<(Predictor, Vec<TrainLogRow>), RunnerError> {
    let nf = input.features.len();
    let (arch, training, base) = match spec {
        ModelSpec::Tcn(t) => (
            Architecture::Tcn(
                TcnConfig::new(nf)
                    .with_channels(t.channels.clone())
                    .with_kernel_size(t.kernel)
                    .with_dilations(t.dilations.clone())
                    .with_dropout(t.dropout)
                    .with_weight_norm(t.weight_norm)
                    .with_target_half(input.target_half),
            ),
            &t.training,
            TrainConfig::new().with_kernel(Some(train_kernel(t.train_kernel))),
        ),
        ModelSpec::Transformer(t) => (
            Architecture::Transformer(
                TransformerConfig::new(nf)
                    .with_input_window(t.input_window)
                    .with_d_model(t.d_model)
                    .with_n_heads(t.heads)
                    .with_encoder_layers(t.encoder_layers)
                    .with_decoder_layers(t.decoder_layers)
                    .with_d_ff(t.feedforward)
                    .with_dropout(t.dropout)
                    .with_target_half(input.target_half)
                    // None for the per-window design: the form models trained before the key
                    // existed hold, so they compare equal when a fine-tune continues them.
                    .with_design(match t.design {
                        gaitcast_spec::model::TransformerDesign::PerWindow => None,
                        gaitcast_spec::model::TransformerDesign::Banded => {
                            Some(gaitcast_models::transformer::TransformerDesign::Banded)
                        }
                    }),
            ),
            &t.training,
            TrainConfig::transformer().with_kernel(Some(train_kernel(t.train_kernel))),
        ),
        ModelSpec::RandomForest(f) => {
            if from.is_some() {
                return Err(RunnerError::Plan(
                    "a random-forest cannot be fine-tuned: use update: retrain".into(),
                ));
            }
            return fit_forest(f, input);
        }
    };
    let mut cfg = train_config(training, input.seed, base);
    if let Some(f) = &from {
        // The recipe's minimum epochs apply to a fine-tune up to its own epochs.
        let min_epochs = cfg.min_epochs.min(f.epochs.max(1));
        cfg = cfg
            .with_max_epochs(f.epochs)
            .with_lr(f.lr)
            .with_min_epochs(min_epochs);
    }
    let (fit_set, mut val_set) = match &input.validation {
        Some(split) => split.clone(),
        None => validation_split(training, input.dataset, &input.train, input.seed)?,
    };
    if from.is_some_and(|f| f.keep_last) {
        // No validation: every epoch runs and the last weights are kept. The validation
        // sequences stay out of the training set all the same, as on every other day.
        val_set.clear();
    }
    let max_epochs = cfg.max_epochs;
    // Shared by the epochs' lines and the checkpoints' notices (never called inside each other).
    let progress = std::cell::RefCell::new(progress);
    let mut on_epoch = |e: &gaitcast_models::EpochLog| {
        progress.borrow_mut()(RunEvent::Epoch(EpochProgress {
            epoch: e.epoch,
            max_epochs,
            train_loss: e.train_loss,
            val_loss: e.val_loss,
            val_auroc: e.val_auroc0,
            best: e.best,
            seconds: e.seconds,
        }))
    };
    // What the checkpoints did (continued a training, could not be used) is a line of the
    // run's progress, as its epochs are.
    let mut notice = |message: &str| progress.borrow_mut()(RunEvent::Notice(message));
    let mut checkpoints = input
        .checkpoints
        .map(|dir| Checkpoints::new(dir, &mut notice));
    let c = checkpoints.as_mut();
    let outcome: TrainOutcome = match &from {
        None => gaitcast_models::Training::new(&arch, input.features, &fit_set, &val_set, &cfg)
            .checkpoints(c)
            .progress(&mut on_epoch)
            .pause_after(input.pause_after)
            .run()?,
        Some(f) => {
            let Some(start) = f.start.network() else {
                return Err(RunnerError::Plan(
                    "cannot fine-tune a random-forest: use update: retrain".into(),
                ));
            };
            gaitcast_models::Training::new(&arch, input.features, &fit_set, &val_set, &cfg)
                .from(start)
                .checkpoints(c)
                .progress(&mut on_epoch)
                .run()?
        }
    };
    let start_row = outcome.log.start.map(|s| TrainLogRow {
        epoch: 0,
        train_loss: f64::NAN,
        val_loss: s.val_loss,
        val_auroc: s.val_auroc0,
        seconds: 0.0,
    });
    let log = start_row
        .into_iter()
        .chain(outcome.log.epochs.iter().map(|e| TrainLogRow {
            epoch: e.epoch as i32,
            train_loss: e.train_loss,
            val_loss: e.val_loss,
            val_auroc: e.val_auroc0,
            seconds: e.seconds,
        }))
        .collect();
    Ok((Predictor::Net(outcome.model), log))
}

fn fit_forest(
    f: &gaitcast_spec::ForestSpec,
    input: &FitInput<'_>,
) -> Result<(Predictor, Vec<TrainLogRow>), RunnerError> {
    let stats: Vec<usize> = f
        .features
        .iter()
        .map(|s| WindowStat::ALL.iter().position(|a| a == s).unwrap_or(0))
        .collect();
    let started = std::time::Instant::now();
    let params = ForestParams::default()
        .n_trees(f.trees)
        .min_samples_leaf(f.min_samples_leaf)
        .min_samples_split(f.min_samples_split)
        .max_depth(f.max_depth)
        .bootstrap(f.bootstrap)
        .max_features(max_features(f.max_features))
        .seed(input.seed)
        .check()?;
    let model = ForestModel::fit(&input.train, input.features, f.window, &stats, &params)?;
    let log = vec![TrainLogRow {
        epoch: 1,
        train_loss: f64::NAN,
        val_loss: None,
        val_auroc: None,
        seconds: started.elapsed().as_secs_f64(),
    }];
    Ok((Predictor::Forest(model), log))
}

/// What a fitted model's training says about whether it learned (one row per model: `day` is
/// 0 for cross-validation, the day for self-labelling).
fn fit_row(day: i32, fitted: &Predictor, log: &[TrainLogRow]) -> FitRow {
    let summary = fitted.training();
    let check = summary.and_then(|s| s.fit_check.as_ref());
    FitRow {
        day,
        epochs_run: summary.map_or(log.len() as i32, |s| s.epochs_run as i32),
        best_epoch: summary.and_then(|s| s.best_epoch).map(|e| e as i32),
        train_loss: check.and_then(|c| c.train_loss),
        chance_loss: check.map(|c| c.chance_loss),
        val_loss: summary.and_then(|s| s.best_val_loss),
        val_auroc: check.and_then(|c| c.val_auroc0),
        val_sequences: summary.map_or(0, |s| s.val_sequences as i64),
        val_users: summary.map(|s| s.val_users.join(",")).unwrap_or_default(),
        validation: summary
            .map(|s| s.config.validation_rule.clone())
            .unwrap_or_default(),
        // A forest has no training curve: `judge_forest` judges it on its training sequences.
        learned: check.is_none_or(|c| c.learned),
        reasons: check.map(|c| c.reasons.join("; ")).unwrap_or_default(),
    }
}

/// The fit check of a forest, which has no training curve: its macro AUROC at offset 0 on the
/// first training sequence of every training user (what it was fitted on, so a forest that
/// learned scores far above chance there). Below [`LEARNED_VAL_AUROC`] it did not learn; the
/// figure goes to `val_auroc` and the rule to `validation`. Other models are left as they are.
fn judge_forest(
    row: &mut FitRow,
    fitted: &Predictor,
    train: &[&Sequence],
    data: &RunData<'_>,
    plan: &RunPlan,
) -> Result<(), RunnerError> {
    if !matches!(fitted, Predictor::Forest(_)) {
        return Ok(());
    }
    let mut seen = std::collections::BTreeSet::new();
    let firsts: Vec<&Sequence> = train
        .iter()
        .copied()
        .filter(|s| seen.insert(s.user.to_string()))
        .collect();
    let auroc = crate::evaluate::macro_auroc_at_k(
        fitted,
        data.dataset,
        "training users",
        &firsts,
        data.eval_start,
        plan.window.target_half,
    )?;
    row.val_auroc = auroc;
    row.validation = format!(
        "forest: macro AUROC at offset 0 on the first training sequence of each of {} training users",
        firsts.len()
    );
    match auroc {
        Some(a) if a >= LEARNED_VAL_AUROC => {}
        Some(a) => {
            row.learned = false;
            row.reasons =
                format!("training-sequence AUROC at offset 0 is {a:.3} (< {LEARNED_VAL_AUROC})");
        }
        None => {
            row.learned = false;
            row.reasons = "no training sequence could be scored".into();
        }
    }
    Ok(())
}

/// The train and test users of a cross-validation fold.
pub fn fold_users(
    fold: &FoldSpec,
    dataset: &str,
    seqs: &[Sequence],
) -> Result<(Vec<String>, Vec<String>), RunnerError> {
    let all = users_of(dataset, seqs);
    let names = |v: &[UserKey]| v.iter().map(|u| u.user.to_string()).collect::<Vec<_>>();
    match fold {
        FoldSpec::LeaveOneUserOut { test_user } => {
            let train = all
                .iter()
                .filter(|u| u.user.as_str() != test_user)
                .map(|u| u.user.to_string())
                .collect();
            Ok((train, vec![test_user.clone()]))
        }
        FoldSpec::KFold { k, seed, index } => {
            let folds = k_fold_by_user(&all, *k, *seed)?;
            let f = folds
                .get(*index)
                .ok_or_else(|| RunnerError::Plan(format!("fold {index} of {k}")))?;
            Ok((names(&f.train), names(&f.test)))
        }
        FoldSpec::Explicit { train, test } => Ok((train.clone(), test.clone())),
    }
}

/// What a run reads.
pub struct RunData<'a> {
    pub dataset: &'a str,
    pub seqs: &'a [Sequence],
    /// A second dataset's name and sequences (external validation), when the spec has one:
    /// every cross-validation model is also scored on each of its users.
    pub test: Option<(&'a str, &'a [Sequence])>,
    /// First scored step: the largest input window of the experiment's models, minus one.
    pub eval_start: usize,
}

pub(crate) fn of_users<'a>(seqs: &'a [Sequence], users: &[String]) -> Vec<&'a Sequence> {
    seqs.iter()
        .filter(|s| users.iter().any(|u| u == s.user.as_str()))
        .collect()
}

fn stored_predictions(
    plan: &RunPlan,
    dataset: &str,
    user: &str,
    est: &[Estimates<'_>],
    out: &mut Vec<PredictionRow>,
) {
    let selected: Vec<&Estimates<'_>> = match plan.store.sequences {
        SequenceSelection::None => return,
        SequenceSelection::All => est.iter().collect(),
        SequenceSelection::First => {
            let mut v: Vec<&Estimates<'_>> = est.iter().collect();
            v.sort_by(|a, b| a.seq.id.cmp(&b.seq.id));
            v.into_iter().take(1).collect()
        }
    };
    for e in selected {
        for &offset in &plan.store.offsets {
            let Some(w) = e.index_of(offset as i32) else {
                continue;
            };
            for t in 0..e.seq.len() {
                let p = e.at(t, w);
                out.push(PredictionRow {
                    dataset: dataset.to_string(),
                    user: user.to_string(),
                    sequence: e.seq.id.clone(),
                    t: t as i32,
                    offset: offset as i32,
                    p: [p[0], p[1], p[2]],
                    label: gaitcast_data::window::label_at(&e.seq.labels, t, offset as isize)
                        .map_or(-1, |c| c.index() as i8),
                });
            }
        }
    }
}

/// Runs one plan; returns its results and the fitted model (the last day's, for the days).
/// Every model is trained here: [`execute_with`] shares the self-labelling day 0 instead.
pub fn execute(
    plan: &RunPlan,
    data: &RunData<'_>,
    progress: &mut dyn FnMut(RunEvent<'_>),
) -> Result<(RunResults, Predictor), RunnerError> {
    execute_with(plan, data, None, progress)
}

/// [`execute`], with a self-labelling run's day-0 model taken from `day0` (the registry's
/// shared models: loaded when checked, else trained once and shared, see [`crate::day0`]).
/// The results are the same as [`execute`]'s.
pub fn execute_with(
    plan: &RunPlan,
    data: &RunData<'_>,
    day0: Option<&Day0Store>,
    progress: &mut dyn FnMut(RunEvent<'_>),
) -> Result<(RunResults, Predictor), RunnerError> {
    execute_in(plan, data, day0, None, progress)
}

/// [`execute_with`], with every network's training checkpointed in `checkpoints` (see
/// [`FitInput::checkpoints`]): an interrupted run executed again continues its trainings
/// from their last finished epochs, and its results are the same.
pub fn execute_in(
    plan: &RunPlan,
    data: &RunData<'_>,
    day0: Option<&Day0Store>,
    checkpoints: Option<&Path>,
    progress: &mut dyn FnMut(RunEvent<'_>),
) -> Result<(RunResults, Predictor), RunnerError> {
    match &plan.protocol {
        RunProtocol::CrossValidation => cross_validation(plan, data, checkpoints, progress),
        RunProtocol::SelfLabellingDays {
            days,
            groups,
            ordering,
            arm,
            update,
            external,
            ..
        } => {
            let new_user = match &plan.fold {
                FoldSpec::LeaveOneUserOut { test_user } => test_user.clone(),
                other => {
                    return Err(RunnerError::Plan(format!(
                        "self-labelling needs a new user, got {other:?}"
                    )));
                }
            };
            let run = DaysRun {
                external: *external,
                new_user: &new_user,
                days: *days,
                groups,
                ordering: *ordering,
                arm,
                update,
            };
            self_labelling(plan, data, &run, day0, checkpoints, progress)
        }
    }
}

fn cross_validation(
    plan: &RunPlan,
    data: &RunData<'_>,
    checkpoints: Option<&Path>,
    progress: &mut dyn FnMut(RunEvent<'_>),
) -> Result<(RunResults, Predictor), RunnerError> {
    let (train_users, test_users) = fold_users(&plan.fold, data.dataset, data.seqs)?;
    // With `select:`, the recipe is chosen inside the training users first.
    let (spec, selection) = match &plan.select {
        Some(s) => {
            let (chosen, rows) = crate::select::choose(plan, s, data, &train_users, progress)?;
            (s.candidates[chosen].clone(), rows)
        }
        None => (plan.spec.clone(), Vec::new()),
    };
    let train = of_users(data.seqs, &train_users);
    let input = FitInput {
        dataset: data.dataset,
        features: &plan.dataset.features,
        target_half: plan.window.target_half,
        seed: plan.seed,
        train,
        validation: None,
        checkpoints,
        pause_after: None,
    };
    let (fitted, train_log) = fit(&spec, &input, progress)?;
    let mut results = RunResults {
        train_log,
        selection,
        ..Default::default()
    };
    results.fits.push(fit_row(0, &fitted, &results.train_log));
    judge_forest(&mut results.fits[0], &fitted, &input.train, data, plan)?;
    let confusion_offsets: Vec<i32> = plan.store.offsets.iter().map(|o| *o as i32).collect();
    // The fold's own test users in the dataset, then every user of the external test dataset:
    // rows are keyed by (dataset, user), so equal user ids in the two never mix.
    let mut scored: Vec<(&str, &[Sequence], String)> = test_users
        .iter()
        .map(|u| (data.dataset, data.seqs, u.clone()))
        .collect();
    if let Some((name, seqs)) = data.test {
        scored.extend(
            users_of(name, seqs)
                .into_iter()
                .map(|u| (name, seqs, u.user.to_string())),
        );
    }
    for (dataset, pool, user) in &scored {
        let seqs = of_users(pool, std::slice::from_ref(user));
        let est: Vec<Estimates<'_>> = seqs
            .iter()
            .map(|s| Estimates::of(&fitted, s))
            .collect::<Result<_, _>>()?;
        let (m, c) = score_user(
            dataset,
            user,
            &est,
            data.eval_start,
            plan.window.target_half,
            &confusion_offsets,
        )?;
        results.metrics.extend(m);
        results.confusion.extend(c);
        stored_predictions(plan, dataset, user, &est, &mut results.predictions);
    }
    // A run is done only when every user it scored has its macro AUROC at k: a user whose
    // labelled steps hold fewer than two classes (or none) would leave a NULL that a mean over
    // users silently skips.
    let unscored: Vec<String> = results
        .metrics
        .iter()
        .filter(|m| m.metric == "auroc" && m.class == "macro" && m.offset == 0 && m.value.is_none())
        .map(|m| {
            format!(
                "{}/{} ({} classes in {} scored steps)",
                m.dataset,
                m.user,
                m.n_classes.unwrap_or(0),
                m.n
            )
        })
        .collect();
    if !unscored.is_empty() && results.metrics.iter().any(|m| m.value.is_some()) {
        return Err(RunnerError::Plan(format!(
            "the run left {} of its users without a macro AUROC at k: {}; a run is done only when every user it scores has one (leave these users out of the test set)",
            unscored.len(),
            unscored.join(", ")
        )));
    }
    if !results.metrics.iter().any(|m| m.value.is_some()) {
        let names: Vec<String> = scored.iter().map(|(d, _, u)| format!("{d}/{u}")).collect();
        return Err(RunnerError::Plan(format!(
            "the run scored no sample: its test users [{}] have no scorable labelled steps{}",
            names.join(", "),
            if scored.is_empty() {
                " (no test user at all)".to_string()
            } else {
                format!(
                    " in the datasets (scoring starts at step {} of each sequence)",
                    data.eval_start
                )
            }
        )));
    }
    Ok((results, fitted))
}

/// The `index`-th permutation (lexicographic) of `0..n`: the order in which ordering `index`
/// tests the new user's groups of sequences (also what [`crate::day0::day_trainings`] keys).
pub(crate) fn permutation(n: usize, mut index: usize) -> Vec<usize> {
    let mut pool: Vec<usize> = (0..n).collect();
    let mut fact: Vec<usize> = (0..n).map(|i| (1..=i).product()).collect();
    fact.reverse();
    let mut out = Vec::with_capacity(n);
    for f in fact.iter().take(n) {
        let i = if *f == 0 {
            0
        } else {
            (index / f).min(pool.len() - 1)
        };
        index %= (*f).max(1);
        out.push(pool.remove(i));
    }
    out
}

mod days;
use days::*;

#[cfg(test)]
mod tests;
