//! One optimiser step at a time, over whatever computes it: burn's autodiff and AdamW
//! ([`BurnStepper`], every architecture and device, a banded Transformer's step optionally
//! fused) or the fused TCN step ([`FusedStepper`]); the training loop ([`super::fit`]) drives
//! them through [`Stepper`], and checkpoints their state through it.

use super::*;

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

/// One optimiser step at a time, over whatever computes it; [`super::fit::fit`] drives it.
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
pub(super) fn net_bytes<N: Module>(net: &N) -> Result<Vec<u8>> {
    net.clone()
        .into_record()
        .into_bytes()
        .map(|b| b.to_vec())
        .map_err(|e| ModelError::Training(format!("encoding weights: {e}")))
}

/// `template` with the weights of [`net_bytes`]'s `bytes` (burn validates every tensor's name
/// and shape, and keeps the parameter ids, which AdamW's state is keyed by).
pub(super) fn net_from_bytes<N: Module>(template: N, bytes: &[u8]) -> Result<N> {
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
