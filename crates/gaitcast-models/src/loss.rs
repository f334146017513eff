//! The training loss: cross-entropy over every offset of the target window.
//!
//! Logits are `[batch, time, 2N+1, classes]` and targets `[batch, time, 2N+1]` (a class index, or
//! −1 for none), so each (step, offset) is a row of `classes` contiguous logits with one target.
//! The loss is the mean over the rows that have a target of `logsumexp(z) − z[target]`.
//!
//! [`window_cross_entropy`] computes it, and its gradient `(softmax(z) − onehot) / count`, in
//! plain Rust in one pass over the logits. Training feeds that gradient back into burn's graph
//! through the surrogate `Σ z · g` (whose gradient with respect to `z` is `g`): on burn-flex that
//! is several times cheaper than differentiating a `log_softmax`, and the loss value does not
//! depend on how a parallel sum was split. [`target_window_loss`] is the same loss written with
//! burn tensor operations, the reference the tests compare against.

use burn::prelude::*;
use burn::tensor::activation::log_softmax;

/// Rows per unit of work; partial sums are per block and added in order, so the result does not
/// depend on the number of threads.
const BLOCK_ROWS: usize = 8192;

/// Loss of one batch.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowLoss {
    /// Sum of the cross-entropies of the targets.
    pub sum: f64,
    /// Number of (step, offset) targets.
    pub count: usize,
    /// `d(sum / count) / dz`, laid out like the logits, when asked for.
    pub grad: Option<Vec<f32>>,
}

impl WindowLoss {
    /// The mean cross-entropy, 0 without targets.
    pub fn mean(&self) -> f64 {
        if self.count == 0 {
            0.0
        } else {
            self.sum / self.count as f64
        }
    }
}

/// Cross-entropy of `logits` (rows of `classes`) against `targets` (one per row, −1 for none);
/// with `grad`, also the gradient of the mean with respect to the logits.
pub fn window_cross_entropy(
    logits: &[f32],
    targets: &[i8],
    classes: usize,
    grad: bool,
) -> WindowLoss {
    assert!(classes > 0, "no classes");
    assert_eq!(
        logits.len(),
        targets.len() * classes,
        "one target per row of logits"
    );
    let count = targets.iter().filter(|&&y| y >= 0).count();
    let scale = if count == 0 { 0.0 } else { 1.0 / count as f32 };
    let mut grads = if grad {
        vec![0f32; logits.len()]
    } else {
        Vec::new()
    };
    let blocks = targets.len().div_ceil(BLOCK_ROWS);
    let mut sums = vec![0f64; blocks];
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .clamp(1, blocks.max(1));
    let blocks_per_thread = blocks.div_ceil(threads).max(1);
    let rows_per_thread = blocks_per_thread * BLOCK_ROWS;
    std::thread::scope(|scope| {
        let mut grad_parts = grads.chunks_mut(rows_per_thread * classes);
        for (k, part_sums) in sums.chunks_mut(blocks_per_thread).enumerate() {
            let g = if grad { grad_parts.next() } else { None };
            let r0 = k * rows_per_thread;
            let r1 = (r0 + rows_per_thread).min(targets.len());
            let z = &logits[r0 * classes..r1 * classes];
            let y = &targets[r0..r1];
            scope.spawn(move || {
                let mut g = g;
                for (b, s) in part_sums.iter_mut().enumerate() {
                    let b0 = b * BLOCK_ROWS;
                    let b1 = (b0 + BLOCK_ROWS).min(y.len());
                    let gb = g.as_deref_mut().map(|g| &mut g[b0 * classes..b1 * classes]);
                    *s = rows_loss(
                        &z[b0 * classes..b1 * classes],
                        &y[b0..b1],
                        classes,
                        scale,
                        gb,
                    );
                }
            });
        }
    });
    WindowLoss {
        sum: sums.iter().sum(),
        count,
        grad: grad.then_some(grads),
    }
}

fn rows_loss(z: &[f32], y: &[i8], classes: usize, scale: f32, mut grad: Option<&mut [f32]>) -> f64 {
    let mut sum = 0f64;
    let mut e = vec![0f32; classes];
    for (r, (row, &target)) in z.chunks_exact(classes).zip(y).enumerate() {
        if target < 0 {
            continue;
        }
        let target = target as usize;
        let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let mut total = 0f32;
        for (ec, &v) in e.iter_mut().zip(row) {
            *ec = (v - max).exp();
            total += *ec;
        }
        sum += f64::from(max + total.ln() - row[target]);
        if let Some(g) = grad.as_deref_mut() {
            let gr = &mut g[r * classes..(r + 1) * classes];
            let inv = scale / total;
            for (gc, &ec) in gr.iter_mut().zip(&e) {
                *gc = ec * inv;
            }
            gr[target] -= scale;
        }
    }
    sum
}

/// Dense one-hot rows (`classes` wide) of `targets`; rows without a target are all zero.
pub fn onehot(targets: &[i8], classes: usize) -> Vec<f32> {
    let mut out = vec![0f32; targets.len() * classes];
    for (r, &y) in targets.iter().enumerate() {
        if y >= 0 {
            out[r * classes + y as usize] = 1.0;
        }
    }
    out
}

/// The loss with burn tensor operations, logits and one-hot targets
/// `[batch, time, 2N+1, classes]`: `−Σ onehot · log_softmax(logits) / count`.
pub fn target_window_loss(logits: Tensor<4>, onehot: Tensor<4>, count: usize) -> Tensor<1> {
    let log_p = log_softmax(logits, 3);
    (log_p * onehot).sum().neg() / (count.max(1) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::init::{ModelRng, uniform_tensor};
    use rand::{Rng, SeedableRng};

    #[test]
    fn plain_rust_loss_and_gradient_equal_burn_autodiff() {
        let device = Device::flex().autodiff();
        let mut rng = ModelRng::seed_from_u64(1);
        // More rows than one block, so the blocked sum is exercised.
        let shape = [3, 700, 5, 3];
        let rows = 3 * 700 * 5;
        let z = uniform_tensor(shape, 3.0, &mut rng, &device).require_grad();
        let targets: Vec<i8> = (0..rows).map(|_| rng.random_range(-1i8..3)).collect();
        let count = targets.iter().filter(|&&y| y >= 0).count();
        let oh = Tensor::<4>::from_data(TensorData::new(onehot(&targets, 3), shape), &device);
        let reference = target_window_loss(z.clone(), oh, count);
        let ref_value = f64::from(reference.clone().into_scalar::<f32>());
        let grads = reference.backward();
        let ref_grad = z
            .grad(&grads)
            .expect("z is tracked")
            .into_data()
            .try_to_vec::<f32>()
            .expect("f32");
        let values = z.into_data().try_to_vec::<f32>().expect("f32");
        let ours = window_cross_entropy(&values, &targets, 3, true);
        assert_eq!(ours.count, count);
        assert!(
            (ours.mean() - ref_value).abs() < 1e-5,
            "{} vs {ref_value}",
            ours.mean()
        );
        let g = ours.grad.expect("asked for");
        let d = g
            .iter()
            .zip(&ref_grad)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f32::max);
        assert!(d < 1e-6, "gradients differ by {d}");
        let no_grad = window_cross_entropy(&values, &targets, 3, false);
        assert_eq!((no_grad.sum, no_grad.grad), (ours.sum, None));
    }
}
