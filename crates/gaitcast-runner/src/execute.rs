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

/// The cells as `pseudo_labels` rows: truth and label by class name, `none` for no walking
/// label and for no label.
fn label_rows(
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
fn shared_day(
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
struct DaysRun<'p> {
    /// The new user is a user of the test dataset (`data.test`); day 0 trains on all of
    /// `data.seqs`.
    external: bool,
    new_user: &'p str,
    days: usize,
    /// The new user's groups of sequence ids, in the rule's order.
    groups: &'p [Vec<String>],
    ordering: usize,
    arm: &'p Arm,
    update: &'p Update,
}

fn self_labelling(
    plan: &RunPlan,
    data: &RunData<'_>,
    run: &DaysRun<'_>,
    day0: Option<&Day0Store>,
    checkpoints: Option<&Path>,
    progress: &mut dyn FnMut(RunEvent<'_>),
) -> Result<(RunResults, Predictor), RunnerError> {
    let DaysRun {
        external,
        new_user,
        days,
        groups,
        ordering,
        arm,
        update,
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
        let from = match (update, &last) {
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
        };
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
            let d = day0_validation_delta(&fitted, val, data.eval_start)?;
            progress(RunEvent::Day {
                day,
                days,
                what: &format!(
                    "δ = {d} from the day-0 model's validation on {} sequences of the training users",
                    val.len()
                ),
            });
            delta = Some(d);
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
            let mut cells = LabelCells::default();
            for e in &est {
                let made = day_labels(e, arm, delta.unwrap_or(0))?;
                cells.add(&made.cells);
                added.push(Sequence {
                    labels: made.labels,
                    ..e.seq.clone()
                });
            }
            quality = Some(cells);
        }
        last = Some(fitted);
    }
    let fitted = last
        .ok_or_else(|| RunnerError::Plan("a self-labelling run needs at least one day".into()))?;
    Ok((results, fitted))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn permutations_enumerate_every_order_once() {
        let mut seen: Vec<Vec<usize>> = (0..6).map(|i| permutation(3, i)).collect();
        assert_eq!(seen[0], vec![0, 1, 2]);
        assert_eq!(seen[5], vec![2, 1, 0]);
        seen.sort();
        seen.dedup();
        assert_eq!(seen.len(), 6);
    }
}
