//! One training from its request to its outcome: the checks of the inputs, the prepared data,
//! the checkpoint key, the starting network, the epochs (through the stepper the kernel
//! chooses) and the summary stored with the model.

use super::fit::{Context, fit};
use super::stepper::{BurnStepper, FusedStepper, net_bytes};
use super::*;

/// Trains `req` (a fine-tune's starting model already checked against it).
pub(super) fn run(req: Training<'_, '_>) -> Result<TrainOutcome> {
    let Training {
        arch,
        features,
        train,
        val,
        cfg,
        start,
        checkpoints,
        progress,
        pause_after,
    } = req;
    let rate_hz = check_inputs(arch, features, train, val, cfg, start.is_some())?;
    // A fine-tune reads inputs the way its starting model does.
    let normalization = match start {
        Some(m) => m.meta.normalization.clone(),
        None => Normalization::fit(train, features)?,
    };
    let window = TargetWindow::new(arch.target_half());
    let ctx = Context::new(cfg, window, &normalization, train, val, features)?;
    let key = match &checkpoints {
        Some(_) => Some(checkpoint_key(arch, cfg, features, &ctx, start)?),
        None => None,
    };
    let mut checkpoints = checkpoints.zip(key);
    let ckpt = checkpoints.as_mut().map(|(c, k)| (&mut **c, k.as_str()));
    let mut no_progress = |_: &EpochLog| {};
    let progress = progress.unwrap_or(&mut no_progress);
    let device = cfg.device.device();
    let mut rng = ModelRng::seed_from_u64(cfg.seed);
    let network = start_network(arch, start, &device.clone().autodiff(), &mut rng)?;
    let (network, log) = fit_network(
        network,
        &ctx,
        start.is_some(),
        &mut rng,
        ckpt,
        (progress, pause_after),
    )?;
    let summary = summary(arch, train, val, start, &ctx, &log);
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

/// The checks before anything is prepared; the sequences' one sampling rate.
fn check_inputs(
    arch: &Architecture,
    features: &[String],
    train: &[&Sequence],
    val: &[&Sequence],
    cfg: &TrainConfig,
    fine_tune: bool,
) -> Result<f64> {
    cfg.check_for(fine_tune)?;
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
    Ok(rate_hz)
}

/// The training's checkpoint key ([`super::checkpoint`]): everything it reads.
fn checkpoint_key(
    arch: &Architecture,
    cfg: &TrainConfig,
    features: &[String],
    ctx: &Context<'_>,
    start: Option<&TrainedModel>,
) -> Result<String> {
    Ok(KeyInputs {
        arch_json: serde_json::to_string(arch)
            .map_err(|e| ModelError::Training(format!("encoding the architecture: {e}")))?,
        cfg_json: serde_json::to_string(cfg).map_err(|e| {
            ModelError::Training(format!("encoding the training configuration: {e}"))
        })?,
        features,
        mean: &ctx.norm.mean,
        std: &ctx.norm.std,
        train: &ctx.train,
        val: &ctx.val,
        val_user: &ctx.val_user,
        start: match start.map(|m| &m.network) {
            Some(Network::Tcn(n)) => Some(net_bytes(n)?),
            Some(Network::Transformer(n)) => Some(net_bytes(n)?),
            None => None,
        },
    }
    .key())
}

/// The network the first step starts from, on the autodiff device `train_device`: `start`'s
/// weights, trainable again, or a fresh one from `rng`.
fn start_network(
    arch: &Architecture,
    start: Option<&TrainedModel>,
    train_device: &Device,
    rng: &mut ModelRng,
) -> Result<Network> {
    Ok(match start {
        // Fork gives them their own graph; the start model is untouched.
        Some(m) => match &m.network {
            Network::Tcn(n) => Network::Tcn(n.clone().train().fork(train_device)),
            Network::Transformer(n) => Network::Transformer(n.clone().train().fork(train_device)),
        },
        None => arch.init(train_device, rng)?,
    })
}

/// The epochs over `network` through the stepper its kernel asks for; the best epoch's
/// network on the plain device and the log. `baseline`: a fine-tune's starting weights are
/// epoch 0.
fn fit_network(
    network: Network,
    ctx: &Context<'_>,
    baseline: bool,
    rng: &mut ModelRng,
    ckpt: Option<(&mut Checkpoints<'_>, &str)>,
    progress: super::fit::Listen<'_>,
) -> Result<(Network, TrainLog)> {
    let cfg = ctx.cfg;
    Ok(match network {
        Network::Tcn(net) => {
            let (net, log) = match cfg.effective_kernel() {
                TrainKernel::Fused => {
                    let mut stepper = FusedStepper::new(&net, cfg);
                    fit(&mut stepper, ctx, baseline, rng, ckpt, progress)?
                }
                TrainKernel::Burn => {
                    let mut stepper = BurnStepper::new(net, cfg);
                    fit(&mut stepper, ctx, baseline, rng, ckpt, progress)?
                }
            };
            (Network::Tcn(net), log)
        }
        Network::Transformer(net) => {
            // The banded design's decoder, head and loss run fused under the fused kernel.
            let mut stepper = BurnStepper::new(net, cfg)
                .with_fused_banded(cfg.effective_kernel() == TrainKernel::Fused);
            let (net, log) = fit(&mut stepper, ctx, baseline, rng, ckpt, progress)?;
            (Network::Transformer(net), log)
        }
    })
}

/// What the model keeps of its training: data, epochs, the kept epoch's validation and the
/// fit check.
fn summary(
    arch: &Architecture,
    train: &[&Sequence],
    val: &[&Sequence],
    start: Option<&TrainedModel>,
    ctx: &Context<'_>,
    log: &TrainLog,
) -> TrainingSummary {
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
    TrainingSummary {
        config: ctx.cfg.clone(),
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
    }
}
