//! Training settings ([`TrainConfig`], burn's `Config`) and where tensors live ([`ComputeDevice`]).

use super::*;

/// Where tensors live. The default build runs on burn-flex (pure Rust, CPU) only; the LibTorch
/// devices need the `tch` feature. Every build knows all the names, so that a model trained on
/// LibTorch (its `config.json` records the training device) loads in a build without the
/// feature; only running on them is refused there ([`try_device`](Self::try_device)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ComputeDevice {
    #[default]
    Flex,
    /// LibTorch on the CPU (feature `tch`).
    LibTorchCpu,
    /// LibTorch on CUDA device `n` (feature `tch`, a CUDA libtorch and a GPU).
    LibTorchCuda(usize),
}

impl ComputeDevice {
    /// Whether this build can run on the device (LibTorch needs the `tch` feature).
    pub fn available(&self) -> bool {
        matches!(self, ComputeDevice::Flex) || cfg!(feature = "tch")
    }

    /// The burn device, without autodiff; an error naming the feature for a LibTorch device in
    /// a build without `tch`.
    #[allow(deprecated)] // burn 0.22 marks its LibTorch devices deprecated; the feature is opt-in.
    pub fn try_device(&self) -> Result<Device> {
        match self {
            ComputeDevice::Flex => Ok(Device::flex()),
            #[cfg(feature = "tch")]
            ComputeDevice::LibTorchCpu => Ok(Device::libtorch()),
            #[cfg(feature = "tch")]
            ComputeDevice::LibTorchCuda(i) => Ok(Device::libtorch_cuda(*i)),
            #[cfg(not(feature = "tch"))]
            ComputeDevice::LibTorchCpu | ComputeDevice::LibTorchCuda(_) => {
                Err(ModelError::Config(format!(
                    "device {self:?} needs gaitcast-models built with the `tch` feature \
                     (LibTorch); this build runs on burn-flex only"
                )))
            }
        }
    }

    /// The burn device, without autodiff.
    ///
    /// # Panics
    ///
    /// For a LibTorch device in a build without the `tch` feature; [`try_device`](Self::try_device)
    /// returns that as an error (training and loading go through it, or through
    /// [`TrainConfig::check`], which refuses such a device).
    pub fn device(&self) -> Device {
        match self.try_device() {
            Ok(device) => device,
            Err(e) => panic!("{e}"),
        }
    }
}

/// How a training step is computed. Both give the same training up to float rounding (same
/// initialisation, crops, shuffles and dropout masks from the seed); see [`crate::fast`] for
/// the TCN's fused step and [`crate::transformer`] for the banded Transformer's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TrainKernel {
    /// burn's autodiff over the `Tcn` module and burn's AdamW (the reference).
    Burn,
    /// On burn-flex only: the TCN's whole step over plain buffers, and the banded
    /// Transformer's (one decoder layer: embedding, encoder, decoder, head and loss by hand).
    /// The per-window Transformer, deeper banded decoders and other devices train through
    /// burn.
    #[default]
    Fused,
}

/// How to train. Defaults suit the TCN; see [`TrainConfig::transformer`].
#[derive(Config, Debug, PartialEq)]
pub struct TrainConfig {
    /// Upper bound on epochs.
    #[config(default = 30)]
    pub max_epochs: usize,
    /// Stop after this many epochs without a validation improvement.
    #[config(default = 5)]
    pub patience: usize,
    /// Epochs that always run: early stopping may not stop before this epoch, and only an
    /// epoch from this one on can be kept as the best (a fine-tune's starting weights stay a
    /// candidate). 1 keeps every epoch eligible.
    #[config(default = 1)]
    pub min_epochs: usize,
    /// Average the validation loss per validation user (each user weighs the same, whatever
    /// their amount of data) instead of over all validation targets pooled.
    #[config(default = false)]
    pub val_loss_per_user: bool,
    /// How the caller chose the validation sequences, in words, for the model card (e.g. "20 %
    /// of every training user's sequences"); empty when not said.
    #[config(default = "String::new()")]
    pub validation_rule: String,
    /// The improvement of the validation loss that resets the patience.
    #[config(default = 0.0)]
    pub min_delta: f64,
    #[config(default = 1e-3)]
    pub lr: f64,
    /// AdamW's decoupled weight decay.
    #[config(default = 1e-2)]
    pub weight_decay: f64,
    /// Clip each parameter's gradient to this L2 norm (off when absent).
    #[config(default = "None")]
    pub grad_clip_norm: Option<f64>,
    /// Crops per optimiser step.
    #[config(default = 32)]
    pub batch_size: usize,
    /// Steps scored per crop (each crop also feeds M steps of history).
    #[config(default = 512)]
    pub crop_len: usize,
    /// Cap on optimiser steps per epoch (all crops when absent).
    #[config(default = "None")]
    pub max_steps_per_epoch: Option<usize>,
    #[config(default = "AugmentConfig::new()")]
    pub augment: AugmentConfig,
    /// Compute the validation AUROC at offset 0 after each epoch.
    #[config(default = true)]
    pub val_auroc: bool,
    #[config(default = 0)]
    pub seed: u64,
    #[config(default = "ComputeDevice::Flex")]
    pub device: ComputeDevice,
    /// How a step is computed. `None` is the burn path: it is what a configuration
    /// written before this field existed (a saved model's card) was trained with.
    #[config(default = "Some(TrainKernel::Fused)")]
    pub kernel: Option<TrainKernel>,
}

impl TrainConfig {
    /// Defaults for the Transformer, which encodes one window per step: short crops, small
    /// batches.
    pub fn transformer() -> Self {
        Self::new().with_crop_len(64).with_batch_size(8)
    }

    pub fn check(&self) -> Result<()> {
        self.check_for(false)
    }

    /// The kernel a network trains with under this configuration: fused only on burn-flex.
    pub fn effective_kernel(&self) -> TrainKernel {
        match (self.kernel, self.device) {
            (Some(TrainKernel::Fused), ComputeDevice::Flex) => TrainKernel::Fused,
            _ => TrainKernel::Burn,
        }
    }

    /// [`check`](Self::check); a fine-tune (`fine_tune`) may also have 0 epochs and a
    /// learning rate of 0.
    pub(super) fn check_for(&self, fine_tune: bool) -> Result<()> {
        let bad = |m: &str| Err(ModelError::Config(format!("training: {m}")));
        if (self.max_epochs == 0 && !fine_tune) || self.batch_size == 0 || self.crop_len == 0 {
            return bad("max_epochs, batch_size and crop_len must be positive");
        }
        if !(self.lr.is_finite() && (self.lr > 0.0 || (fine_tune && self.lr == 0.0))) {
            return bad(if fine_tune {
                "the learning rate must be >= 0"
            } else {
                "the learning rate must be positive"
            });
        }
        if !(self.weight_decay.is_finite() && self.weight_decay >= 0.0) {
            return bad("the weight decay must be >= 0");
        }
        if self
            .grad_clip_norm
            .is_some_and(|g| !(g.is_finite() && g > 0.0))
        {
            return bad("the gradient clipping norm must be positive");
        }
        if self.max_steps_per_epoch == Some(0) {
            return bad("max_steps_per_epoch must be positive");
        }
        // Before any tensor exists: the training loop takes the device from here.
        self.device.try_device()?;
        if self.min_epochs == 0 || (self.min_epochs > self.max_epochs && self.max_epochs > 0) {
            return bad(&format!(
                "min_epochs must be in 1..=max_epochs ({}), got {}",
                self.max_epochs, self.min_epochs
            ));
        }
        self.augment.check()
    }
}
