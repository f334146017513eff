//! Seeded randomness for the networks: parameter initialisation and dropout masks.
//!
//! burn's own initialisers and its `Dropout` layer draw from the backend's random generator,
//! which burn-flex keeps in one process-wide slot. Two trainings running on two threads (the
//! test harness, a local worker pool) would interleave their draws and stop being reproducible.
//! Every random number of this crate therefore comes from a [`ChaCha8Rng`] owned by the caller:
//! parameters are drawn here and handed to burn as data, and dropout masks are drawn here and
//! multiplied in. A seed fixes a training run completely.

use burn::module::{ModuleMapper, Param};
use burn::prelude::*;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// The generator used everywhere in the crate.
pub type ModelRng = ChaCha8Rng;

/// A float parameter of `shape` drawn uniformly from `[-bound, bound]`.
pub fn uniform_param<const D: usize>(
    shape: [usize; D],
    bound: f64,
    rng: &mut ModelRng,
    device: &Device,
) -> Param<Tensor<D>> {
    Param::from_tensor(uniform_tensor(shape, bound, rng, device))
}

/// A float tensor of `shape` drawn uniformly from `[-bound, bound]`.
pub fn uniform_tensor<const D: usize>(
    shape: [usize; D],
    bound: f64,
    rng: &mut ModelRng,
    device: &Device,
) -> Tensor<D> {
    let n: usize = shape.iter().product();
    let b = bound as f32;
    let values: Vec<f32> = (0..n).map(|_| rng.random_range(-b..=b)).collect();
    Tensor::from_data(TensorData::new(values, shape), device)
}

/// A float parameter of `shape` filled with `value`.
pub fn constant_param<const D: usize>(
    shape: [usize; D],
    value: f32,
    device: &Device,
) -> Param<Tensor<D>> {
    let n: usize = shape.iter().product();
    Param::from_tensor(Tensor::from_data(
        TensorData::new(vec![value; n], shape),
        device,
    ))
}

/// Inverted-dropout mask: each element is 0 with probability `prob`, else `1 / (1 − prob)`.
pub fn dropout_mask<const D: usize>(
    shape: [usize; D],
    prob: f64,
    rng: &mut ModelRng,
    device: &Device,
) -> Tensor<D> {
    let n: usize = shape.iter().product();
    let keep = (1.0 - prob) as f32;
    let scale = 1.0 / keep;
    let values: Vec<f32> = (0..n)
        .map(|_| {
            if rng.random::<f32>() < keep {
                scale
            } else {
                0.0
            }
        })
        .collect();
    Tensor::from_data(TensorData::new(values, shape), device)
}

/// Applies dropout with a seeded mask when `rng` is given and `prob > 0`; the identity otherwise
/// (inference, validation).
pub fn dropout<const D: usize>(x: Tensor<D>, prob: f64, rng: Option<&mut ModelRng>) -> Tensor<D> {
    match rng {
        Some(rng) if prob > 0.0 => {
            let mask = dropout_mask(x.dims(), prob, rng, &x.device());
            x * mask
        }
        _ => x,
    }
}

/// Re-draws every float parameter of a module built by burn's layer constructors, so that its
/// initial values come from the crate's seeded generator instead of the backend's.
///
/// The rule mirrors burn's (and PyTorch's) defaults for the layers the Transformer uses:
/// a `Linear` weight `[d_in, d_out]` and the bias after it are uniform in `±1/√d_in`;
/// layer-norm `gamma` and `beta` keep their constants (1 and 0).
pub struct SeededInit<'a> {
    rng: &'a mut ModelRng,
    path: Vec<String>,
    last_fan_in: usize,
}

impl<'a> SeededInit<'a> {
    pub fn new(rng: &'a mut ModelRng) -> Self {
        Self {
            rng,
            path: Vec::new(),
            last_fan_in: 1,
        }
    }
}

impl ModuleMapper for SeededInit<'_> {
    fn enter_module(&mut self, name: &str, _container_type: &str) {
        self.path.push(name.to_string());
    }

    fn exit_module(&mut self, _name: &str, _container_type: &str) {
        self.path.pop();
    }

    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let name = self.path.last().map(String::as_str).unwrap_or("");
        if name == "gamma" || name == "beta" {
            return param;
        }
        let rng = &mut *self.rng;
        let fan_in = &mut self.last_fan_in;
        param.map(|t| {
            let dims = t.dims();
            if D >= 2 {
                *fan_in = dims[0].max(1);
            }
            let bound = 1.0 / (*fan_in as f64).sqrt();
            // A fresh tensor is a new leaf: carry the gradient tracking of the one it replaces.
            let tracked = t.is_require_grad();
            uniform_tensor(dims, bound, rng, &t.device()).set_require_grad(tracked)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn masks_are_seeded_and_scaled() {
        let device = Device::flex();
        let a = dropout_mask([4, 50], 0.25, &mut ModelRng::seed_from_u64(3), &device);
        let b = dropout_mask([4, 50], 0.25, &mut ModelRng::seed_from_u64(3), &device);
        let va = a.into_data().try_to_vec::<f32>().expect("f32 mask");
        assert_eq!(va, b.into_data().try_to_vec::<f32>().expect("f32 mask"));
        assert!(
            va.iter()
                .all(|&v| v == 0.0 || (v - 1.0 / 0.75).abs() < 1e-6)
        );
        let dropped = va.iter().filter(|&&v| v == 0.0).count();
        assert!((20..80).contains(&dropped), "{dropped} of 200 dropped");
    }
}
