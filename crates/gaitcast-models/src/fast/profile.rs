//! Where the fused step's time goes, for the `bench` example: real crops and batches of the
//! given sequences, timed part by part ([`StepTimings`]) with batch building timed apart.

use std::time::{Duration, Instant};

use gaitcast_data::Sequence;
use gaitcast_data::window::TargetWindow;
use rand::SeedableRng;

use super::{AdamW, FastTcn};
use crate::batch::{CropShape, batches, make_batch, plan_crops, prepare};
use crate::error::{ModelError, Result};
use crate::init::ModelRng;
use crate::norm::Normalization;
use crate::tcn::TcnConfig;
use crate::train::TrainConfig;

/// Where a step's time went, summed over steps.
#[derive(Debug, Clone, Copy, Default)]
pub struct StepTimings {
    pub steps: usize,
    /// Input transpose, convolution products with their bias, ReLU and dropout masks (one
    /// pass, crop by crop), residuals (forward).
    pub conv_forward: Duration,
    /// The head fused with the loss, tile by tile: its product, softmax, cross-entropy and
    /// gradient, the bias gradient, and its two gradient products.
    pub head_and_loss: Duration,
    /// The convolutions' backward (products, masks).
    pub conv_backward: Duration,
    /// Weight norm backward, clipping and AdamW.
    pub optimizer: Duration,
}

impl StepTimings {
    /// `(label, milliseconds per step)` of each part.
    pub fn per_step_ms(&self) -> Vec<(&'static str, f64)> {
        let n = self.steps.max(1) as f64;
        let ms = |d: Duration| d.as_secs_f64() * 1e3 / n;
        vec![
            ("conv forward with bias+relu+dropout", ms(self.conv_forward)),
            ("head+loss+head backward", ms(self.head_and_loss)),
            ("conv backward", ms(self.conv_backward)),
            ("optimizer", ms(self.optimizer)),
        ]
    }
}

/// The parts of `steps` fused steps of a fresh `tcn` on `train` at `cfg`'s batch and crop
/// shape (the first `warmup` steps not counted), and the time spent building their batches.
pub fn profile_steps(
    tcn: &TcnConfig,
    features: &[String],
    train: &[&Sequence],
    cfg: &TrainConfig,
    warmup: usize,
    steps: usize,
) -> Result<(StepTimings, Duration)> {
    let device = burn::prelude::Device::flex();
    let mut rng = ModelRng::seed_from_u64(cfg.seed);
    let net = tcn.init(&device, &mut rng)?;
    let window = TargetWindow::new(tcn.target_half);
    let norm = Normalization::fit(train, features)?;
    let prepared = prepare(train, features, window)?;
    let shape = CropShape {
        history: tcn.receptive_field() - 1,
        len: cfg.crop_len,
    };
    let is_angle: Vec<bool> = features.iter().map(|f| f.contains("angle")).collect();
    let mut fast = FastTcn::new(
        &net,
        AdamW::new(
            cfg.weight_decay as f32,
            cfg.grad_clip_norm.map(|g| g as f32),
        ),
    );
    let mut batch_time = Duration::ZERO;
    let mut done = 0;
    while done < warmup + steps {
        let crops = plan_crops(&prepared, shape, Some(&mut rng));
        let groups = batches(crops, cfg.batch_size, Some(&mut rng));
        if groups.is_empty() {
            return Err(ModelError::Training("no crops to profile".into()));
        }
        for group in &groups {
            if done == warmup {
                fast.timings = StepTimings::default();
                batch_time = Duration::ZERO;
            }
            if done == warmup + steps {
                break;
            }
            let t = Instant::now();
            let batch = make_batch(
                &prepared,
                group,
                shape,
                window,
                tcn.n_classes,
                &norm,
                Some((&cfg.augment, &is_angle, &mut rng)),
            );
            batch_time += t.elapsed();
            fast.step(&batch, cfg.lr, &mut rng);
            done += 1;
        }
    }
    Ok((fast.timings, batch_time))
}
