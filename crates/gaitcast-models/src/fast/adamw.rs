//! AdamW over the fused slots with burn's arithmetic (per-parameter gradient clipping, then
//! burn-optim's `AdamW` update), and its state for training checkpoints.

use super::FastTcn;

/// AdamW's settings, as burn's `AdamWConfig` has them (β₁ 0.9, β₂ 0.999, ε 1e-5).
#[derive(Debug, Clone, Copy)]
pub(crate) struct AdamW {
    pub beta_1: f32,
    pub beta_2: f32,
    pub epsilon: f32,
    pub weight_decay: f32,
    /// Clip each parameter's gradient to this L2 norm.
    pub clip_norm: Option<f32>,
}

impl AdamW {
    /// burn's defaults with `weight_decay` and optional per-parameter norm clipping.
    pub fn new(weight_decay: f32, clip_norm: Option<f32>) -> Self {
        Self {
            beta_1: 0.9,
            beta_2: 0.999,
            epsilon: 1e-5,
            weight_decay,
            clip_norm,
        }
    }
}

impl FastTcn {
    /// What the next step reads from the past: AdamW's step count and every slot's value and
    /// two moments, in slot order (a training checkpoint's stepper state).
    pub fn optimizer_state(&self) -> (i32, Vec<[&[f32]; 3]>) {
        let slots = self
            .slots
            .iter()
            .map(|s| [s.value.as_slice(), &s.m1, &s.m2])
            .collect();
        (self.time, slots)
    }

    /// Restores [`FastTcn::optimizer_state`]'s values; an error (and nothing changed) when
    /// their count or lengths are not this network's.
    pub fn restore_optimizer_state(
        &mut self,
        time: i32,
        slots: Vec<[Vec<f32>; 3]>,
    ) -> std::result::Result<(), String> {
        if slots.len() != self.slots.len() {
            return Err(format!(
                "the fused TCN state has {} tensors, the network {}",
                slots.len(),
                self.slots.len()
            ));
        }
        for (i, (s, new)) in self.slots.iter().zip(&slots).enumerate() {
            if let Some(v) = new.iter().find(|v| v.len() != s.value.len()) {
                return Err(format!(
                    "tensor {i} of the fused TCN state has {} values, the network's {}",
                    v.len(),
                    s.value.len()
                ));
            }
        }
        self.time = time;
        for (s, [value, m1, m2]) in self.slots.iter_mut().zip(slots) {
            (s.value, s.m1, s.m2) = (value, m1, m2);
        }
        Ok(())
    }

    /// Per-parameter gradient clipping and AdamW, burn's arithmetic.
    pub(super) fn adam_step(&mut self, lr: f64) {
        self.time += 1;
        let a = self.adam;
        let t = self.time;
        let c1 = 1f32 - a.beta_1.powi(t);
        let c2 = 1f32 - a.beta_2.powi(t);
        let decay = (1.0 - lr * f64::from(a.weight_decay)) as f32;
        let lr32 = lr as f32;
        let (f1, f2) = (1.0 - a.beta_1, 1.0 - a.beta_2);
        for s in &mut self.slots {
            if let Some(max) = a.clip_norm {
                let norm = s.grad.iter().map(|&g| g * g).sum::<f32>().sqrt();
                let coef = (max / (norm + f32::MIN_POSITIVE)).min(1.0);
                s.grad.iter_mut().for_each(|g| *g *= coef);
            }
            for (((w, &g), m1), m2) in s
                .value
                .iter_mut()
                .zip(&s.grad)
                .zip(&mut s.m1)
                .zip(&mut s.m2)
            {
                *m1 = *m1 * a.beta_1 + g * f1;
                *m2 = *m2 * a.beta_2 + g * g * f2;
                let delta = (*m1 / c1) / ((*m2 / c2).sqrt() + a.epsilon);
                *w = *w * decay - delta * lr32;
            }
        }
    }
}
