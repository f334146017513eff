//! What the training loop and the batch predictor need from a network.
//!
//! Both architectures map a stretch of normalised input, `[batch, features, time]`, to the
//! target-window logits of its steps, `[batch, time, 2N+1, classes]`, with the same meaning: the
//! output at step `t` is computed from inputs `t − M ..= t` (zeros before the first input). The
//! TCN gets this from causal convolutions over the whole stretch; the Transformer encodes one
//! input window per step. `skip` drops the first outputs, which a crop computes only to warm up
//! the history of the steps after them; the Transformer uses it to avoid encoding them at all.

use burn::module::Module;
use burn::prelude::*;

use crate::init::ModelRng;

/// A network over target windows (see the module docs).
pub trait SequenceNet: Module + Sized {
    /// Logits `[batch, time − skip, 2N+1, classes]` of the steps `skip..time` of the input
    /// `[batch, features, time]`. Dropout is active only when `rng` is given.
    fn forward_tail(&self, x: Tensor<3>, skip: usize, rng: Option<&mut ModelRng>) -> Tensor<4>;

    /// M + 1: the inputs an output depends on.
    fn input_window(&self) -> usize;

    /// N.
    fn target_half(&self) -> usize;

    /// Number of classes.
    fn n_classes(&self) -> usize;

    /// How many steps batch prediction computes per forward pass (memory bound).
    fn chunk_len(&self) -> usize;

    /// The banded Transformer inside, whose training step has a fused form
    /// ([`crate::transformer`]'s `fused` module); `None` for every other network.
    fn banded(&self) -> Option<&crate::transformer::BandedTransformer> {
        None
    }
}
