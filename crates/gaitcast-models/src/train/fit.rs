//! The training loop shared by training and fine-tuning: crops, batches, AdamW steps, the
//! per-epoch validation and early stopping.

use super::*;

/// Training from scratch (`start` = `None`) or from `start`'s weights.
#[allow(clippy::too_many_arguments)]
pub(super) fn run(
    start: Option<&TrainedModel>,
    arch: &Architecture,
    features: &[String],
    train: &[&Sequence],
    val: &[&Sequence],
    cfg: &TrainConfig,
    checkpoints: Option<&mut Checkpoints<'_>>,
    progress: &mut dyn FnMut(&EpochLog),
) -> Result<TrainOutcome> {
    cfg.check_for(start.is_some())?;
    arch.check()?;
    if features.len() != arch.n_features() {
        return Err(ModelError::Config(format!(
            "the {} is configured for {} features but {} are named",
            arch.name(),
            arch.n_features(),
            features.len()
        )));
    }
    if arch.n_classes() != Class::ALL.len() {
        return Err(ModelError::Config(format!(
            "the data has {} classes, the {} {}",
            Class::ALL.len(),
            arch.name(),
            arch.n_classes()
        )));
    }
    if train.is_empty() {
        return Err(ModelError::Training("no training sequences".into()));
    }
    let rate_hz = train[0].rate_hz;
    if let Some(s) = train.iter().chain(val).find(|s| s.rate_hz != rate_hz) {
        return Err(ModelError::Input(format!(
            "sequence {} is sampled at {} Hz, the others at {rate_hz} Hz",
            s.id, s.rate_hz
        )));
    }
    let window = TargetWindow::new(arch.target_half());
    // A fine-tune reads inputs the way its starting model does.
    let normalization = match start {
        Some(m) => m.meta.normalization.clone(),
        None => Normalization::fit(train, features)?,
    };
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
        norm: &normalization,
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
    let key = match &checkpoints {
        Some(_) => Some(
            KeyInputs {
                arch_json: serde_json::to_string(arch)
                    .map_err(|e| ModelError::Training(format!("encoding the architecture: {e}")))?,
                cfg_json: serde_json::to_string(cfg).map_err(|e| {
                    ModelError::Training(format!("encoding the training configuration: {e}"))
                })?,
                features,
                mean: &normalization.mean,
                std: &normalization.std,
                train: &ctx.train,
                val: &ctx.val,
                val_user: &ctx.val_user,
                start: match start.map(|m| &m.network) {
                    Some(Network::Tcn(n)) => Some(net_bytes(n)?),
                    Some(Network::Transformer(n)) => Some(net_bytes(n)?),
                    None => None,
                },
            }
            .key(),
        ),
        None => None,
    };
    let mut checkpoints = checkpoints.zip(key);
    let ckpt = checkpoints.as_mut().map(|(c, k)| (&mut **c, k.as_str()));
    let device = cfg.device.device();
    let train_device = device.clone().autodiff();
    let mut rng = ModelRng::seed_from_u64(cfg.seed);
    let network = match start {
        // The starting weights, trainable again, on the autodiff device (fork gives them their
        // own graph; the start model is untouched).
        Some(m) => match &m.network {
            Network::Tcn(n) => Network::Tcn(n.clone().train().fork(&train_device)),
            Network::Transformer(n) => Network::Transformer(n.clone().train().fork(&train_device)),
        },
        None => arch.init(&train_device, &mut rng)?,
    };
    let baseline = start.is_some();
    let (network, log) = match network {
        Network::Tcn(net) => {
            let (net, log) = match cfg.effective_kernel() {
                TrainKernel::Fused => {
                    let mut stepper = FusedStepper::new(&net, cfg);
                    fit(&mut stepper, &ctx, baseline, &mut rng, ckpt, progress)?
                }
                TrainKernel::Burn => {
                    let mut stepper = BurnStepper::new(net, cfg);
                    fit(&mut stepper, &ctx, baseline, &mut rng, ckpt, progress)?
                }
            };
            (Network::Tcn(net), log)
        }
        Network::Transformer(net) => {
            // The banded design's decoder, head and loss run fused under the fused kernel.
            let mut stepper = BurnStepper::new(net, cfg)
                .with_fused_banded(cfg.effective_kernel() == TrainKernel::Fused);
            let (net, log) = fit(&mut stepper, &ctx, baseline, &mut rng, ckpt, progress)?;
            (Network::Transformer(net), log)
        }
    };
    let best = log
        .best_epoch
        .and_then(|e| log.epochs.iter().find(|l| l.epoch == e));
    let fit_check = FitCheck::judge(
        chance_loss(&ctx.train, arch.n_classes()),
        best.map(|l| l.train_loss),
        match (log.best_epoch, log.start) {
            (Some(0), Some(s)) => s.val_auroc0,
            _ => best.and_then(|l| l.val_auroc0),
        },
    );
    let (best_val_loss, best_val_auroc0) = match (log.best_epoch, log.start) {
        (Some(0), Some(s)) => (s.val_loss, s.val_auroc0),
        _ => (
            best.and_then(|l| l.val_loss),
            best.and_then(|l| l.val_auroc0),
        ),
    };
    let users = |seqs: &[&Sequence]| {
        let mut u: Vec<String> = seqs.iter().map(|s| s.user.to_string()).collect();
        u.sort();
        u.dedup();
        u
    };
    let summary = TrainingSummary {
        config: cfg.clone(),
        train_sequences: train.len(),
        val_sequences: val.len(),
        train_users: users(train),
        val_users: users(val),
        epochs_run: log.epochs.len(),
        best_epoch: log.best_epoch,
        best_val_loss,
        best_val_auroc0,
        fine_tuned_from: start.map(|m| FineTuneStart {
            training: m.meta.training.clone().map(Box::new),
            val_loss: log.start.and_then(|s| s.val_loss),
            val_auroc0: log.start.and_then(|s| s.val_auroc0),
        }),
        fit_check: Some(fit_check),
    };
    let meta = ModelMeta {
        architecture: arch.clone(),
        features: features.to_vec(),
        classes: Class::ALL.to_vec(),
        rate_hz,
        normalization,
        training: Some(summary),
    };
    Ok(TrainOutcome {
        model: TrainedModel::new(meta, network, device)?,
        log,
    })
}

/// Everything an epoch reads.
pub(super) struct Context<'a> {
    cfg: &'a TrainConfig,
    window: TargetWindow,
    norm: &'a Normalization,
    train: Vec<Prepared>,
    val: Vec<Prepared>,
    /// The user (an index) of each validation sequence.
    val_user: Vec<usize>,
    is_angle: Vec<bool>,
}

pub(super) fn input_tensor(batch: &Batch, device: &Device) -> Tensor<3> {
    Tensor::<3>::from_data(
        TensorData::new(
            batch.x.clone(),
            [batch.size, batch.features, batch.input_len],
        ),
        device,
    )
}

pub(super) fn read_f32<const D: usize>(t: Tensor<D>) -> Result<Vec<f32>> {
    t.into_data()
        .try_to_vec::<f32>()
        .map_err(|e| ModelError::Training(format!("reading logits: {e:?}")))
}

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
    progress: &mut dyn FnMut(&EpochLog),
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
    // Validation batches, one group per user when the loss is averaged per user (a batch never
    // mixes users then), else one group for all.
    let val_crops = plan_crops(&ctx.val, shape, None);
    let val_batches: Vec<Vec<Vec<Crop>>> = if cfg.val_loss_per_user {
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
    let no_validation = val_batches.iter().all(Vec::is_empty);
    let mut log = TrainLog {
        epochs: Vec::new(),
        best_epoch: None,
        stopped_early: false,
        start: None,
    };
    let mut best: Option<(f64, N)> = None;
    let mut since_best = 0usize;
    let mut first_epoch = 1;
    let resumed = match &mut checkpoints {
        Some((c, key)) => {
            let template = stepper.current();
            c.load(
                key,
                |b| net_from_bytes(template.clone(), b),
                |b| stepper.load_state(b),
            )
        }
        None => None,
    };
    if let Some(st) = resumed {
        if let Some((c, _)) = &mut checkpoints {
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
        }
        *rng = st.rng;
        since_best = st.since_best;
        best = st.best;
        log = st.log;
        first_epoch = if log.stopped_early {
            cfg.max_epochs + 1
        } else {
            st.epoch + 1
        };
    } else if baseline {
        let start_net = stepper.current();
        let (val_loss, val_auroc0) = if no_validation {
            (None, None)
        } else {
            evaluate(stepper, &start_net, ctx, shape, &val_batches, classes)?
        };
        if val_loss.is_some() {
            log.start = Some(StartEval {
                val_loss,
                val_auroc0,
            });
        }
        best = Some((val_loss.unwrap_or(f64::INFINITY), start_net));
        log.best_epoch = Some(0);
    }
    for epoch in first_epoch..=cfg.max_epochs {
        let started = Instant::now();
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
        let eval_net = stepper.current();
        let (val_loss, val_auroc0) = if no_validation {
            (None, None)
        } else {
            evaluate(stepper, &eval_net, ctx, shape, &val_batches, classes)?
        };
        // Lower validation loss is better; without validation the last epoch is the best.
        // Epochs before `min_epochs` are never kept.
        let eligible = epoch >= cfg.min_epochs;
        let improved = eligible
            && match (val_loss, &best) {
                (None, _) => true,
                (Some(_), None) => true,
                (Some(v), Some((b, _))) => v < b - cfg.min_delta,
            };
        if improved {
            best = Some((val_loss.unwrap_or(f64::NEG_INFINITY), eval_net));
            log.best_epoch = Some(epoch);
            since_best = 0;
        } else {
            since_best += 1;
        }
        let entry = EpochLog {
            epoch,
            train_loss: loss_sum / target_sum as f64,
            val_loss,
            val_auroc0,
            seconds: started.elapsed().as_secs_f64(),
            steps,
            best: improved,
        };
        log.epochs.push(entry);
        let stop =
            eligible && val_loss.is_some() && since_best >= cfg.patience && epoch < cfg.max_epochs;
        log.stopped_early = stop;
        if let Some((c, key)) = &mut checkpoints {
            let state = State {
                epoch,
                rng: rng.clone(),
                since_best,
                best,
                log,
            };
            c.save(key, &state, &stepper.save_state()?, net_bytes);
            (best, log) = (state.best, state.log);
        }
        progress(log.epochs.last().expect("this epoch's entry"));
        if stop {
            break;
        }
    }
    let (_, net) = best.ok_or_else(|| ModelError::Training("no epoch finished".into()))?;
    Ok((net, log))
}

/// One optimiser step at a time, over whatever computes it; [`fit`] drives it.
pub(super) trait Stepper<N> {
    /// `(classes, input window M + 1)` of the network.
    fn geometry(&self) -> (usize, usize);
    /// One optimiser step on `batch` (dropout from `rng`); the batch's mean loss. A non-finite
    /// loss is returned (the caller stops), the weights may or may not have moved.
    fn step(&mut self, batch: &Batch, window: usize, lr: f64, rng: &mut ModelRng) -> Result<f64>;
    /// The current weights as a network on the plain device.
    fn current(&self) -> N;
    /// Logits `[size][output_len][2N+1][classes]` of `batch` without dropout from the
    /// stepper's own fused forward (its training weights), where it has one; `None`: the
    /// caller runs burn's forward.
    fn eval_logits(&mut self, _batch: &Batch) -> Option<Result<Vec<f32>>> {
        None
    }
    /// Everything the next step reads from earlier steps (weights, optimiser state), as bytes
    /// for a training checkpoint.
    fn save_state(&self) -> Result<Vec<u8>>;
    /// Restores [`Stepper::save_state`]'s bytes; an error when they do not fit this network.
    fn load_state(&mut self, bytes: &[u8]) -> Result<()>;
}

/// A network's weights as burn's record bytes (a training checkpoint's best weights).
fn net_bytes<N: Module>(net: &N) -> Result<Vec<u8>> {
    net.clone()
        .into_record()
        .into_bytes()
        .map(|b| b.to_vec())
        .map_err(|e| ModelError::Training(format!("encoding weights: {e}")))
}

/// `template` with the weights of [`net_bytes`]'s `bytes` (burn validates every tensor's name
/// and shape, and keeps the parameter ids, which AdamW's state is keyed by).
fn net_from_bytes<N: Module>(template: N, bytes: &[u8]) -> Result<N> {
    let record =
        burn::store::ModuleRecord::from_bytes(burn::tensor::Bytes::from_bytes_vec(bytes.to_vec()))
            .map_err(|e| ModelError::Training(format!("decoding weights: {e}")))?;
    template
        .try_load_record(record)
        .map_err(|e| ModelError::Training(format!("loading weights: {e}")))
}

/// burn's autodiff and burn's AdamW over the module itself: every architecture, every device.
pub(super) struct BurnStepper<N> {
    /// On the autodiff device; `None` only inside a step.
    net: Option<N>,
    optim: burn::optim::ModuleOptimizer,
    device: Device,
    /// Compute a banded Transformer's loss and gradients with its fused decoder
    /// ([`crate::transformer`]) where it fits.
    fused_banded: bool,
}

impl<N: SequenceNet> BurnStepper<N> {
    pub(super) fn new(net: N, cfg: &TrainConfig) -> Self {
        let device = net
            .devices()
            .first()
            .cloned()
            .unwrap_or_else(|| cfg.device.device());
        let optim = AdamWConfig::new()
            .with_weight_decay(cfg.weight_decay as f32)
            .with_grad_clipping(
                cfg.grad_clip_norm
                    .map(|g| GradientClippingConfig::Norm(g as f32)),
            )
            .init();
        Self {
            net: Some(net),
            optim,
            device,
            fused_banded: false,
        }
    }

    pub(super) fn with_fused_banded(mut self, fused: bool) -> Self {
        self.fused_banded = fused;
        self
    }

    fn net(&self) -> &N {
        self.net
            .as_ref()
            .expect("the network is back after every step")
    }

    /// `net`'s banded Transformer when its step and forward run fused here.
    fn fused<'n>(&self, net: &'n N) -> Option<&'n crate::transformer::BandedTransformer> {
        net.banded().filter(|b| self.fused_banded && b.fused_fits())
    }
}

impl<N: SequenceNet> Stepper<N> for BurnStepper<N> {
    fn geometry(&self) -> (usize, usize) {
        (self.net().n_classes(), self.net().input_window())
    }

    fn step(&mut self, batch: &Batch, window: usize, lr: f64, rng: &mut ModelRng) -> Result<f64> {
        let net = self
            .net
            .take()
            .ok_or_else(|| ModelError::Training("a failed step lost the network".into()))?;
        let classes = net.n_classes();
        let x = input_tensor(batch, &self.device);
        if let Some(banded) = self.fused(&net) {
            let loss = banded.fused_loss(x, batch.skip, &batch.targets, Some(rng))?;
            let Some(surrogate) = loss.surrogate else {
                self.net = Some(net);
                return Ok(loss.mean);
            };
            let grads = GradientsParams::from_grads(surrogate.backward(), &net);
            self.net = Some(self.optim.step(lr, net, grads));
            return Ok(loss.mean);
        }
        let logits = net.forward_tail(x, batch.skip, Some(rng));
        let shape = logits.dims();
        if shape != [batch.size, batch.output_len, window, classes] {
            return Err(ModelError::Training(format!(
                "the network returned logits of shape {shape:?} for a batch of {} × {} steps",
                batch.size, batch.output_len
            )));
        }
        // The loss and its gradient in plain Rust, fed back through `Σ logits · g`.
        let loss = window_cross_entropy(&read_f32(logits.clone())?, &batch.targets, classes, true);
        let value = loss.mean();
        if !value.is_finite() {
            self.net = Some(net);
            return Ok(value);
        }
        let g = loss.grad.unwrap_or_default();
        let g = Tensor::<4>::from_data(TensorData::new(g, shape), &self.device);
        let surrogate = (logits * g).sum();
        let grads = GradientsParams::from_grads(surrogate.backward(), &net);
        self.net = Some(self.optim.step(lr, net, grads));
        Ok(value)
    }

    fn current(&self) -> N {
        self.net().valid()
    }

    fn eval_logits(&mut self, batch: &Batch) -> Option<Result<Vec<f32>>> {
        let banded = self.fused(self.net())?;
        Some(banded.fused_logits(input_tensor(batch, &self.device), batch.skip))
    }

    fn save_state(&self) -> Result<Vec<u8>> {
        let mut blobs = Blobs::default();
        blobs.put(&net_bytes(self.net())?);
        let optim = self
            .optim
            .into_bytes()
            .map_err(|e| ModelError::Training(format!("encoding AdamW's state: {e}")))?;
        blobs.put(&optim);
        Ok(blobs.0)
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<()> {
        let bad = |why: String| ModelError::Training(format!("the stepper state {why}"));
        let mut blobs = BlobReader::new(bytes);
        let net = blobs.next_blob().map_err(bad)?;
        let optim = blobs.next_blob().map_err(bad)?;
        if !blobs.is_empty() {
            return Err(bad("has bytes after its last blob".into()));
        }
        let net = net_from_bytes(self.net().clone(), net)?;
        let optim = self
            .optim
            .clone()
            .from_bytes(burn::tensor::Bytes::from_bytes_vec(optim.to_vec()))
            .map_err(|e| bad(format!("has an AdamW state that does not load: {e}")))?;
        self.net = Some(net);
        self.optim = optim;
        Ok(())
    }
}

/// The fused TCN step ([`crate::fast`]).
pub(super) struct FusedStepper {
    fast: crate::fast::FastTcn,
}

impl FusedStepper {
    pub(super) fn new(net: &crate::tcn::Tcn, cfg: &TrainConfig) -> Self {
        let adam = crate::fast::AdamW::new(
            cfg.weight_decay as f32,
            cfg.grad_clip_norm.map(|g| g as f32),
        );
        Self {
            fast: crate::fast::FastTcn::new(net, adam),
        }
    }
}

impl Stepper<crate::tcn::Tcn> for FusedStepper {
    fn geometry(&self) -> (usize, usize) {
        self.fast.geometry()
    }

    fn step(&mut self, batch: &Batch, _window: usize, lr: f64, rng: &mut ModelRng) -> Result<f64> {
        Ok(self.fast.step(batch, lr, rng))
    }

    fn current(&self) -> crate::tcn::Tcn {
        self.fast.to_tcn()
    }

    fn eval_logits(&mut self, batch: &Batch) -> Option<Result<Vec<f32>>> {
        Some(Ok(self.fast.logits(
            &batch.x,
            batch.size,
            batch.input_len,
            batch.skip,
        )))
    }

    /// AdamW's step count, then each slot's value and two moments, one blob each.
    fn save_state(&self) -> Result<Vec<u8>> {
        let (time, slots) = self.fast.optimizer_state();
        let mut blobs = Blobs::default();
        blobs.put(&time.to_le_bytes());
        for slot in slots {
            slot.iter().for_each(|v| blobs.put(&f32_bytes(v)));
        }
        Ok(blobs.0)
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<()> {
        let bad = |why: String| ModelError::Training(format!("the fused TCN state {why}"));
        let mut blobs = BlobReader::new(bytes);
        let time = blobs.next_blob().map_err(bad)?;
        let time = i32::from_le_bytes(
            time.try_into()
                .map_err(|_| bad(format!("has a step count of {} bytes", time.len())))?,
        );
        let mut slots = Vec::new();
        while !blobs.is_empty() {
            let mut slot: [Vec<f32>; 3] = Default::default();
            for v in &mut slot {
                let blob = blobs.next_blob().map_err(bad)?;
                *v = f32s(blob)
                    .ok_or_else(|| bad(format!("has a tensor of {} bytes", blob.len())))?;
            }
            slots.push(slot);
        }
        self.fast
            .restore_optimizer_state(time, slots)
            .map_err(ModelError::Training)
    }
}

/// Validation loss and AUROC at offset 0 of `net` (plain device; the stepper's current
/// weights) over `groups`, through the stepper's fused forward where it has one.
/// `users` holds one group of batches per user when the loss is averaged per user (the mean of
/// the users' mean losses), else a single group (the mean over all targets).
pub(super) fn evaluate<N: SequenceNet, S: Stepper<N>>(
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
