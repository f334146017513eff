//! Models for gaitcast: the paper's TCN, an encoder–decoder Transformer and the Random Forest
//! baseline; their training, batch and streaming inference, and artifacts.
//!
//! At every step `k` a model reads the last M + 1 samples of the thigh signals and estimates
//! the walking mode (SA, LG, SD) at every offset of the target window `k − N ..= k + N`
//! (paper Sec. II). The networks emit that whole window at once:
//!
//! - [`tcn`]: the temporal convolutional network (three residual blocks of causal dilated
//!   convolutions, receptive field 57) with a per-timestep head of `(2N+1) × 3` logits;
//! - [`transformer`]: a drop-in encoder–decoder Transformer over the same input window, whose
//!   learned decoder queries each decode a run of target offsets;
//! - [`forest`]: the Random Forest over handcrafted window features (offset 0 only), and
//!   [`ForestModel`], a fitted forest with the signals, window and statistics it reads;
//! - [`predictor`]: [`Predictor`], the one interface over every fitted model: target-window
//!   probabilities of a sequence, save to a model folder and load back (any architecture);
//! - [`train`]: cross-entropy over every offset of the target window on long crops, AdamW,
//!   early stopping on held-out users, seeded and reproducible, one entry point ([`Training`]);
//!   [`Training::from`] continues from a trained model's weights and keeps its normalisation;
//! - [`model`]: [`TrainedModel`] (network + features, classes, rate, normalisation) and batch
//!   prediction, `[t][2N+1][3]` probabilities;
//! - [`stream`]: [`TcnStreamer`], one sample in, the target window out, with a ring buffer per
//!   convolution (equal to the batch pass);
//! - [`artifact`]: save and load a network's model folder (`weights.bpk`, `config.json`,
//!   `MODEL_CARD.md`; a forest's holds `forest.json`, `config.json`, `MODEL_CARD.md`);
//! - [`loss`]: the target-window cross-entropy and its gradient;
//! - [`fast`]: the fused TCN training step (forward, loss, backward and AdamW over plain
//!   buffers, burn-flex GEMMs), the default `TrainKernel`; checked against burn's autodiff;
//! - [`norm`], [`batch`], [`init`], [`net`]: normalisation, crops and batches, seeded
//!   randomness, the network contract.
//!
//! Both networks map normalised inputs `[batch, features, time]` to logits
//! `[batch, time, 2N+1, classes]` ([`SequenceNet`]); step `t` depends on inputs `t − M ..= t`
//! only, with zeros before the first sample.
//!
//! Only this crate knows burn. Tensors live on burn-flex (pure Rust, CPU, its SIMD kernels and
//! rayon pool on; `RAYON_NUM_THREADS` caps the threads) by default.
//!
//! **LibTorch (optional).** The `tch` cargo feature, off by default and enabled by nothing in
//! the workspace, forwards to burn's LibTorch backend (burn-tch, which burn 0.22 marks
//! deprecated) and makes [`ComputeDevice::LibTorchCpu`] / [`ComputeDevice::LibTorchCuda`] usable
//! for training ([`TrainConfig::device`]: the TCN then trains through burn's autodiff, the fused
//! kernel being burn-flex's) and loading ([`TrainedModel::load_on`]). Every build knows the
//! device names, so a model trained on LibTorch loads in a build without the feature, which
//! only refuses to run on LibTorch (a [`ModelError::Config`] naming the feature). burn-tch 0.22
//! uses tch 0.22, which wants libtorch **2.9.0**: the torch 2.9.0 wheel from PyPI ships it
//! (`torch/lib`, `torch/include`; its CUDA build runs on the CPU device without a GPU):
//!
//! ```text
//! export LIBTORCH_USE_PYTORCH=1 LD_LIBRARY_PATH="$(python3 -c 'import torch, os; print(os.path.dirname(torch.__file__))')/lib"
//! CARGO_TARGET_DIR=~/.cache/gaitcast-tch cargo test --workspace --features gaitcast-models/tch --test tch
//! ```
//!
//! (`LIBTORCH=<dir>` instead of `LIBTORCH_USE_PYTORCH=1` for an unpacked libtorch; the binaries
//! carry no rpath, hence `LD_LIBRARY_PATH`.) `bench/tch.sh` does this, `tests/tch.rs` is the
//! test, `examples/tch_bench.rs` times the step beside the burn-flex kernels. The feature
//! changes the features of crates under burn-flex (tch's own dependencies), so it gets its own
//! target dir rather than a second burn stack in the default one. A newer torch (2.15) does not
//! build: its headers need C++20 and torch-sys compiles with `-std=c++17`. `LibTorchCuda` is
//! untested (no GPU here).
//!
//! All randomness (initialisation, crops, shuffling, augmentation, dropout) comes from seeded
//! generators owned by the caller ([`init`]), never from the backend's process-wide one, so a
//! training run is reproducible for a seed even with other trainings in the same process.
//!
//! ```no_run
//! use gaitcast_models::{Architecture, TcnConfig, TcnStreamer, TrainConfig, TrainedModel, Training};
//! # fn main() -> Result<(), gaitcast_models::ModelError> {
//! let seqs = gaitcast_data::synth::generate(&Default::default()).expect("synthetic data");
//! let (fit, val): (Vec<_>, Vec<_>) = seqs.iter().partition(|s| s.user.as_str() != "u05");
//! let features = vec!["left_thigh_angle".to_string(), "right_thigh_angle".to_string()];
//! let arch = Architecture::Tcn(TcnConfig::new(2));
//! let cfg = TrainConfig::new().with_max_epochs(5);
//! let outcome = Training::new(&arch, &features, &fit, &val, &cfg).run()?;
//! outcome.model.save("model")?;
//! let model = TrainedModel::load("model")?;
//! let probs = model.predict_sequence(&seqs[0])?; // [t][121][3]
//! let mut stream = TcnStreamer::new(&model)?;
//! let first = stream.push(&[seqs[0].columns[0][0], seqs[0].columns[1][0]])?;
//! assert!((first[0] - probs[0]).abs() < 1e-5);
//! # Ok(()) }
//! ```

pub mod artifact;
pub mod batch;
pub mod error;
pub mod fast;
pub mod forest;
pub mod init;
pub mod loss;
pub mod model;
pub mod net;
pub mod norm;
pub mod predictor;
mod simd;
pub mod stream;
pub mod tcn;
pub mod train;
pub mod transformer;

pub use batch::AugmentConfig;
pub use error::ModelError;
pub use forest::ForestModel;
pub use loss::{WindowLoss, target_window_loss, window_cross_entropy};
pub use model::{Architecture, ModelMeta, Network, TrainedModel};
pub use net::SequenceNet;
pub use norm::Normalization;
pub use predictor::Predictor;
pub use stream::TcnStreamer;
pub use tcn::{Tcn, TcnConfig};
pub use train::{
    Checkpoints, ComputeDevice, EpochLog, FineTuneStart, FitCheck, LEARNED_LOSS_RATIO,
    LEARNED_VAL_AUROC, StartEval, TrainConfig, TrainKernel, TrainLog, TrainOutcome, Training,
    TrainingSummary, split_validation, split_validation_share,
};
pub use transformer::{TransformerConfig, WindowTransformer};

#[cfg(test)]
mod testutil;
