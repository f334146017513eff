//! The epochs' loop shared by training and fine-tuning: crops, batches, the stepper's steps,
//! the per-epoch validation, early stopping and the checkpoints.

use super::stepper::{Stepper, input_tensor, net_bytes, net_from_bytes, read_f32};
use super::*;

/// Everything an epoch reads.
pub(super) struct Context<'a> {
    pub(super) cfg: &'a TrainConfig,
    window: TargetWindow,
    pub(super) norm: &'a Normalization,
    pub(super) train: Vec<Prepared>,
    pub(super) val: Vec<Prepared>,
    /// The user (an index) of each validation sequence.
    pub(super) val_user: Vec<usize>,
    is_angle: Vec<bool>,
}

impl<'a> Context<'a> {
    /// `train` and `val` prepared for crops of `window`'s targets, normalised by `norm`; an
    /// error when they do not fit `features` or no training sample is labelled.
    pub(super) fn new(
        cfg: &'a TrainConfig,
        window: TargetWindow,
        norm: &'a Normalization,
        train: &[&Sequence],
        val: &[&Sequence],
        features: &[String],
    ) -> Result<Self> {
        // Each validation sequence's user, as an index, for the per-user validation loss.
        let mut val_user_names: Vec<&str> = val.iter().map(|s| s.user.as_str()).collect();
        val_user_names.sort_unstable();
        val_user_names.dedup();
        let val_user = val
            .iter()
            .map(|s| val_user_names.binary_search(&s.user.as_str()).unwrap_or(0))
            .collect();
        let ctx = Context {
            cfg,
            window,
            norm,
            train: prepare(train, features, window)?,
            val: prepare(val, features, window)?,
            val_user,
            is_angle: features.iter().map(|f| f.contains("angle")).collect(),
        };
        if ctx.train.iter().all(|s| s.targets.iter().all(|&c| c < 0)) {
            return Err(ModelError::Training(
                "the training sequences have no labelled samples".into(),
            ));
        }
        Ok(ctx)
    }
}

/// What a training tells its caller and when it stops for it: the per-epoch callback, and the
/// epoch after which it pauses ([`super::Training::pause_after`]).
pub(super) type Listen<'p> = (&'p mut dyn FnMut(&EpochLog), Option<usize>);

/// The training loop over a network on the autodiff device; returns the best epoch's network
/// on the plain device. With `baseline` (fine-tuning) the network's starting weights are
/// evaluated first and count as epoch 0 (returned when no epoch beats them, or when there are
/// no epochs).
///
/// With `checkpoints` (and the training's key) the state after every epoch is written there,
/// and a training whose checkpoint is there continues after its last finished epoch, bit for
/// bit as if it had not stopped ([`super::checkpoint`]).
pub(super) fn fit<N, S>(
    stepper: &mut S,
    ctx: &Context<'_>,
    baseline: bool,
    rng: &mut ModelRng,
    mut checkpoints: Option<(&mut Checkpoints<'_>, &str)>,
    (progress, pause_after): Listen<'_>,
) -> Result<(N, TrainLog)>
where
    N: SequenceNet,
    S: Stepper<N>,
{
    let cfg = ctx.cfg;
    let (classes, input_window) = stepper.geometry();
    let shape = CropShape {
        history: input_window - 1,
        len: cfg.crop_len,
    };
    let val = Validation::plan(ctx, shape, classes);
    let (mut st, first_epoch) = match resume(stepper, cfg, &mut checkpoints, rng) {
        Some(resumed) => resumed,
        None => (Stopping::start(stepper, ctx, &val, baseline)?, 1),
    };
    for epoch in first_epoch..=cfg.max_epochs {
        // A pause ends the training here, as an interruption would; it continues from the
        // checkpoint of the epoch before.
        if pause_after.is_some_and(|p| epoch > p) {
            st.log.paused = true;
            break;
        }
        let started = Instant::now();
        let (train_loss, steps) = train_epoch(stepper, ctx, shape, classes, epoch, rng)?;
        let eval_net = stepper.current();
        let (val_loss, val_auroc0) = val.score(stepper, &eval_net, ctx)?;
        let improved = st.judge(epoch, val_loss, eval_net, cfg);
        st.log.epochs.push(EpochLog {
            epoch,
            train_loss,
            val_loss,
            val_auroc0,
            seconds: started.elapsed().as_secs_f64(),
            steps,
            best: improved,
        });
        let stop = epoch >= cfg.min_epochs
            && val_loss.is_some()
            && st.since_best >= cfg.patience
            && epoch < cfg.max_epochs;
        st.log.stopped_early = stop;
        if let Some((c, key)) = &mut checkpoints {
            st = st.save(c, key, epoch, rng, stepper)?;
        }
        progress(st.log.epochs.last().expect("this epoch's entry"));
        if stop {
            break;
        }
    }
    let net = match st.best {
        Some((_, net)) => net,
        // Paused before `min_epochs`: no epoch may be kept yet; the caller reads the log, and
        // the weights it gets are the last epoch's.
        None if st.log.paused => stepper.current(),
        None => return Err(ModelError::Training("no epoch finished".into())),
    };
    Ok((net, st.log))
}

/// Early stopping's state between epochs: the best weights so far with their validation loss,
/// the epochs since them, and the log.
struct Stopping<N> {
    best: Option<(f64, N)>,
    since_best: usize,
    log: TrainLog,
}

impl<N: SequenceNet> Stopping<N> {
    /// The state before the first epoch: nothing yet, or (`baseline`) the stepper's starting
    /// weights as epoch 0, with their validation.
    fn start<S: Stepper<N>>(
        stepper: &mut S,
        ctx: &Context<'_>,
        val: &Validation,
        baseline: bool,
    ) -> Result<Self> {
        let mut st = Stopping {
            best: None,
            since_best: 0,
            log: TrainLog {
                epochs: Vec::new(),
                best_epoch: None,
                stopped_early: false,
                paused: false,
                start: None,
            },
        };
        if baseline {
            let start_net = stepper.current();
            let (val_loss, val_auroc0) = val.score(stepper, &start_net, ctx)?;
            if val_loss.is_some() {
                st.log.start = Some(StartEval {
                    val_loss,
                    val_auroc0,
                });
            }
            st.best = Some((val_loss.unwrap_or(f64::INFINITY), start_net));
            st.log.best_epoch = Some(0);
        }
        Ok(st)
    }

    /// Takes `epoch`'s validation loss and weights `net`: whether they are the best so far
    /// (then kept) or one more epoch without improvement.
    fn judge(&mut self, epoch: usize, val_loss: Option<f64>, net: N, cfg: &TrainConfig) -> bool {
        // Lower validation loss is better; without validation the last epoch is the best.
        // Epochs before `min_epochs` are never kept.
        let eligible = epoch >= cfg.min_epochs;
        let improved = eligible
            && match (val_loss, &self.best) {
                (None, _) => true,
                (Some(_), None) => true,
                (Some(v), Some((b, _))) => v < b - cfg.min_delta,
            };
        if improved {
            self.best = Some((val_loss.unwrap_or(f64::NEG_INFINITY), net));
            self.log.best_epoch = Some(epoch);
            self.since_best = 0;
        } else {
            self.since_best += 1;
        }
        improved
    }

    /// Writes the state after `epoch` (the generator at `rng`, the stepper's own) into the
    /// checkpoint of `key`.
    fn save<S: Stepper<N>>(
        self,
        checkpoints: &mut Checkpoints<'_>,
        key: &str,
        epoch: usize,
        rng: &ModelRng,
        stepper: &S,
    ) -> Result<Self> {
        let state = State {
            epoch,
            rng: rng.clone(),
            since_best: self.since_best,
            best: self.best,
            log: self.log,
        };
        checkpoints.save(key, &state, &stepper.save_state()?, net_bytes);
        Ok(Stopping {
            best: state.best,
            since_best: state.since_best,
            log: state.log,
        })
    }
}

/// The state of an interrupted training from its checkpoint (the stepper's and the
/// generator's restored), and the epoch it continues with (past the last when it had
/// finished); `None` without checkpoints or a usable one.
fn resume<N: SequenceNet, S: Stepper<N>>(
    stepper: &mut S,
    cfg: &TrainConfig,
    checkpoints: &mut Option<(&mut Checkpoints<'_>, &str)>,
    rng: &mut ModelRng,
) -> Option<(Stopping<N>, usize)> {
    let (c, key) = checkpoints.as_mut()?;
    let template = stepper.current();
    let st = c.load(
        key,
        |b| net_from_bytes(template.clone(), b),
        |b| stepper.load_state(b),
    )?;
    c.say(&if st.log.stopped_early || st.epoch >= cfg.max_epochs {
        format!(
            "its training had finished (epoch {} of {}): taken from its checkpoint",
            st.epoch, cfg.max_epochs
        )
    } else {
        format!(
            "continuing its training after epoch {} of {}, from its checkpoint",
            st.epoch, cfg.max_epochs
        )
    });
    *rng = st.rng;
    let first_epoch = if st.log.stopped_early {
        cfg.max_epochs + 1
    } else {
        st.epoch + 1
    };
    let resumed = Stopping {
        best: st.best,
        since_best: st.since_best,
        log: st.log,
    };
    Some((resumed, first_epoch))
}

/// One epoch's optimiser steps over fresh crops and batches from `rng`: the mean training loss
/// per target and the steps taken.
fn train_epoch<N, S: Stepper<N>>(
    stepper: &mut S,
    ctx: &Context<'_>,
    shape: CropShape,
    classes: usize,
    epoch: usize,
    rng: &mut ModelRng,
) -> Result<(f64, usize)> {
    let cfg = ctx.cfg;
    let crops = plan_crops(&ctx.train, shape, Some(rng));
    let mut groups = batches(crops, cfg.batch_size, Some(rng));
    if let Some(max) = cfg.max_steps_per_epoch {
        groups.truncate(max);
    }
    let (mut loss_sum, mut target_sum, mut steps) = (0f64, 0usize, 0usize);
    for group in &groups {
        let batch = make_batch(
            &ctx.train,
            group,
            shape,
            ctx.window,
            classes,
            ctx.norm,
            Some((&cfg.augment, &ctx.is_angle, rng)),
        );
        if batch.count == 0 {
            continue;
        }
        let value = stepper.step(&batch, ctx.window.len(), cfg.lr, rng)?;
        if !value.is_finite() {
            return Err(ModelError::Training(format!(
                "the loss became {value} in epoch {epoch}, step {}",
                steps + 1
            )));
        }
        loss_sum += value * batch.count as f64;
        target_sum += batch.count;
        steps += 1;
    }
    if target_sum == 0 {
        return Err(ModelError::Training(format!(
            "epoch {epoch} had no targets to train on"
        )));
    }
    Ok((loss_sum / target_sum as f64, steps))
}

/// The validation batches, planned once: one group per user when the loss is averaged per
/// user (a batch never mixes users then), else one group for all.
struct Validation {
    groups: Vec<Vec<Vec<Crop>>>,
    shape: CropShape,
    classes: usize,
}

impl Validation {
    fn plan(ctx: &Context<'_>, shape: CropShape, classes: usize) -> Self {
        let cfg = ctx.cfg;
        let val_crops = plan_crops(&ctx.val, shape, None);
        let groups = if cfg.val_loss_per_user {
            let mut by_user: std::collections::BTreeMap<usize, Vec<Crop>> = Default::default();
            for c in val_crops {
                by_user.entry(ctx.val_user[c.seq]).or_default().push(c);
            }
            by_user
                .into_values()
                .map(|crops| batches(crops, cfg.batch_size, None))
                .collect()
        } else {
            vec![batches(val_crops, cfg.batch_size, None)]
        };
        Self {
            groups,
            shape,
            classes,
        }
    }

    /// [`evaluate`] of `net` over the validation batches; `(None, None)` without any.
    fn score<N: SequenceNet, S: Stepper<N>>(
        &self,
        stepper: &mut S,
        net: &N,
        ctx: &Context<'_>,
    ) -> Result<(Option<f64>, Option<f64>)> {
        if self.groups.iter().all(Vec::is_empty) {
            return Ok((None, None));
        }
        evaluate(stepper, net, ctx, self.shape, &self.groups, self.classes)
    }
}

/// Validation loss and AUROC at offset 0 of `net` (plain device; the stepper's current
/// weights) over `groups`, through the stepper's fused forward where it has one.
/// `users` holds one group of batches per user when the loss is averaged per user (the mean of
/// the users' mean losses), else a single group (the mean over all targets).
fn evaluate<N: SequenceNet, S: Stepper<N>>(
    stepper: &mut S,
    net: &N,
    ctx: &Context<'_>,
    shape: CropShape,
    users: &[Vec<Vec<Crop>>],
    classes: usize,
) -> Result<(Option<f64>, Option<f64>)> {
    let device = net
        .devices()
        .first()
        .cloned()
        .ok_or_else(|| ModelError::Training("the network has no device".into()))?;
    let mut probs0: Vec<f32> = Vec::new();
    let mut labels0: Vec<usize> = Vec::new();
    let half = ctx.window.half;
    let mut means: Vec<f64> = Vec::new();
    for groups in users {
        let (mut loss_sum, mut count) = (0f64, 0usize);
        for group in groups {
            let batch = make_batch(&ctx.val, group, shape, ctx.window, classes, ctx.norm, None);
            if batch.count == 0 {
                continue;
            }
            // The fused kernels' own forward where the stepper has one, as its step does.
            let (z, shape) = match stepper.eval_logits(&batch) {
                Some(z) => (
                    z?,
                    [batch.size, batch.output_len, ctx.window.len(), classes],
                ),
                None => {
                    let logits = net.forward_tail(input_tensor(&batch, &device), batch.skip, None);
                    let shape = logits.dims();
                    (read_f32(logits)?, shape)
                }
            };
            if ctx.cfg.val_auroc {
                let [b, t, w, c] = shape;
                for step in 0..b * t {
                    let label = batch.targets[step * w + half];
                    if label < 0 {
                        continue;
                    }
                    let row = &z[(step * w + half) * c..][..c];
                    let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                    let total: f32 = row.iter().map(|&v| (v - max).exp()).sum();
                    probs0.extend(row.iter().map(|&v| (v - max).exp() / total));
                    labels0.push(label as usize);
                }
            }
            let loss = window_cross_entropy(&z, &batch.targets, classes, false);
            loss_sum += loss.sum;
            count += loss.count;
        }
        if count > 0 {
            means.push(loss_sum / count as f64);
        }
    }
    if means.is_empty() {
        return Ok((None, None));
    }
    let auroc = if labels0.is_empty() {
        None
    } else {
        gaitcast_eval::ovr_macro_auroc(&probs0, classes, &labels0)
            .ok()
            .map(|a| a.macro_auroc)
    };
    Ok((Some(means.iter().sum::<f64>() / means.len() as f64), auroc))
}
