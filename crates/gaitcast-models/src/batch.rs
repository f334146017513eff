//! Crops of whole sequences and the dense batches the networks train on.
//!
//! A network is trained on long stretches of sequences in one pass, not one window at a time: a
//! crop feeds `M + L` consecutive samples and scores the last `L` steps, whose input windows lie
//! wholly inside the crop, so each scored output is exactly what the full-sequence pass gives.
//! The first crop of a sequence starts at its first sample and scores every step (the
//! full-sequence pass sees zeros before the start too). Later crops follow every `L` steps from a
//! random phase, so an epoch scores each step about once, in different crop positions from epoch
//! to epoch.
//!
//! Targets are the dense `[offset][class]` one-hot of `gaitcast_data::window::target_matrix`
//! over the whole sequence: an offset whose step falls outside the sequence, or on an excluded
//! sample, has no target and adds nothing to the loss.

use gaitcast_data::Sequence;
use gaitcast_data::window::{TargetWindow, target_matrix};
use rand::Rng;
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};

use burn::config::Config;

use crate::error::{ModelError, Result};
use crate::init::ModelRng;
use crate::norm::{Normalization, select_columns};

/// Per-crop augmentation of the raw inputs, applied before normalisation.
///
/// Each crop draws, per feature, a gain `g ~ U[1 − gain, 1 + gain]` (sensor scale) and, for
/// angle features (names containing `angle`), an offset `o ~ U[−a, +a]` with
/// `a = angle_offset_deg` (mounting and drift); the network sees `g·x + o`. Zero (the default) switches either off.
#[derive(Config, Debug, PartialEq)]
pub struct AugmentConfig {
    /// Half-range of the additive angle offset, in the angle's unit (degrees).
    #[config(default = 0.0)]
    pub angle_offset_deg: f64,
    /// Half-range of the multiplicative gain around 1.
    #[config(default = 0.0)]
    pub gain: f64,
}

impl AugmentConfig {
    pub fn check(&self) -> Result<()> {
        let offset_ok = self.angle_offset_deg >= 0.0 && self.angle_offset_deg.is_finite();
        if !offset_ok || !(0.0..1.0).contains(&self.gain) {
            return Err(ModelError::Config(format!(
                "augmentation needs an angle offset >= 0 and a gain in [0, 1), got {} and {}",
                self.angle_offset_deg, self.gain
            )));
        }
        Ok(())
    }

    fn is_off(&self) -> bool {
        self.angle_offset_deg == 0.0 && self.gain == 0.0
    }
}

/// One sequence, reduced to what training reads.
#[derive(Debug, Clone)]
pub(crate) struct Prepared {
    /// Selected features in the model's order, raw units, `[feature][t]`.
    pub raw: Vec<Vec<f32>>,
    /// `[t][offset]` class index or −1 (no target).
    pub targets: Vec<i8>,
    pub len: usize,
}

/// Selects the model's features of each sequence and builds its target matrix.
pub(crate) fn prepare(
    seqs: &[&Sequence],
    features: &[String],
    window: TargetWindow,
) -> Result<Vec<Prepared>> {
    seqs.iter()
        .map(|s| {
            s.check_shape().map_err(ModelError::Input)?;
            let raw = select_columns(s, features)?
                .into_iter()
                .map(<[f32]>::to_vec)
                .collect();
            Ok(Prepared {
                raw,
                targets: target_matrix(&s.labels, window),
                len: s.len(),
            })
        })
        .collect()
}

/// A stretch of one sequence: inputs from `start`, outputs scored from `start + skip`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub(crate) struct Crop {
    pub seq: usize,
    pub start: usize,
    /// 0 for a crop at the sequence start, M otherwise.
    pub skip: usize,
}

/// Crop geometry: `history` = M, `len` = L steps scored per crop.
#[derive(Debug, Clone, Copy)]
pub(crate) struct CropShape {
    pub history: usize,
    pub len: usize,
}

impl CropShape {
    /// Samples fed per crop, M + L.
    pub fn input_len(&self) -> usize {
        self.history + self.len
    }

    /// Steps scored by a crop with this `skip`.
    pub fn output_len(&self, skip: usize) -> usize {
        self.input_len() - skip
    }
}

/// The crops covering every sequence once; with `rng`, later crops start at a random phase.
pub(crate) fn plan_crops(
    seqs: &[Prepared],
    shape: CropShape,
    rng: Option<&mut ModelRng>,
) -> Vec<Crop> {
    let mut rng = rng;
    let mut crops = Vec::new();
    for (i, s) in seqs.iter().enumerate() {
        if s.len == 0 {
            continue;
        }
        crops.push(Crop {
            seq: i,
            start: 0,
            skip: 0,
        });
        // The first crop scores steps [0, M + L); the next ones score L steps each.
        let shift = match rng.as_deref_mut() {
            Some(r) => r.random_range(0..shape.len),
            None => 0,
        };
        let mut first_scored = shape.input_len() - shift;
        while first_scored < s.len {
            crops.push(Crop {
                seq: i,
                start: first_scored - shape.history,
                skip: shape.history,
            });
            first_scored += shape.len;
        }
    }
    crops
}

/// Groups crops into batches of one kind (same `skip`), shuffled when `rng` is given.
pub(crate) fn batches(
    mut crops: Vec<Crop>,
    batch_size: usize,
    rng: Option<&mut ModelRng>,
) -> Vec<Vec<Crop>> {
    let mut rng = rng;
    if let Some(r) = rng.as_deref_mut() {
        crops.shuffle(r);
    }
    let (starts, rest): (Vec<Crop>, Vec<Crop>) = crops.into_iter().partition(|c| c.skip == 0);
    let mut out: Vec<Vec<Crop>> = Vec::new();
    for group in [starts, rest] {
        out.extend(group.chunks(batch_size).map(<[Crop]>::to_vec));
    }
    if let Some(r) = rng {
        out.shuffle(r);
    }
    out
}

/// A dense batch, ready to become tensors.
#[derive(Debug)]
pub(crate) struct Batch {
    pub size: usize,
    pub features: usize,
    pub input_len: usize,
    pub skip: usize,
    pub output_len: usize,
    /// `[batch][feature][input_len]`, normalised.
    pub x: Vec<f32>,
    /// `[batch][output_len][offset]` the target class, −1 where there is none (the layout of the
    /// logits without the class axis).
    pub targets: Vec<i8>,
    /// Number of (step, offset) targets in the batch.
    pub count: usize,
}

/// Builds the dense batch of `crops` (all of one `skip`).
pub(crate) fn make_batch(
    seqs: &[Prepared],
    crops: &[Crop],
    shape: CropShape,
    window: TargetWindow,
    n_classes: usize,
    norm: &Normalization,
    augment: Option<(&AugmentConfig, &[bool], &mut ModelRng)>,
) -> Batch {
    let size = crops.len();
    let features = norm.len();
    let input_len = shape.input_len();
    let skip = crops.first().map_or(0, |c| c.skip);
    let output_len = shape.output_len(skip);
    let w = window.len();
    let mut x = vec![0f32; size * features * input_len];
    let mut targets = vec![-1i8; size * w * output_len];
    let mut count = 0usize;
    let mut augment = augment.filter(|(a, _, _)| !a.is_off());
    for (b, crop) in crops.iter().enumerate() {
        let s = &seqs[crop.seq];
        let end = (crop.start + input_len).min(s.len);
        for f in 0..features {
            let (gain, offset) = match augment.as_mut() {
                Some((a, is_angle, rng)) => {
                    let g = if a.gain > 0.0 {
                        rng.random_range(1.0 - a.gain..=1.0 + a.gain) as f32
                    } else {
                        1.0
                    };
                    let o = if is_angle[f] && a.angle_offset_deg > 0.0 {
                        rng.random_range(-a.angle_offset_deg..=a.angle_offset_deg) as f32
                    } else {
                        0.0
                    };
                    (g, o)
                }
                None => (1.0, 0.0),
            };
            let dst = &mut x[(b * features + f) * input_len..][..input_len];
            for (d, &v) in dst.iter_mut().zip(&s.raw[f][crop.start..end]) {
                *d = norm.apply(f, gain * v + offset);
            }
            // Beyond the sequence end the input stays 0; those steps have no targets.
        }
        for j in 0..output_len {
            let t = crop.start + crop.skip + j;
            if t >= s.len {
                break;
            }
            let row = &s.targets[t * w..(t + 1) * w];
            let dst = &mut targets[(b * output_len + j) * w..][..w];
            for (d, &c) in dst.iter_mut().zip(row) {
                if c >= 0 && (c as usize) < n_classes {
                    *d = c;
                    count += 1;
                }
            }
        }
    }
    Batch {
        size,
        features,
        input_len,
        skip,
        output_len,
        x,
        targets,
        count,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn prepared(len: usize) -> Prepared {
        Prepared {
            raw: vec![(0..len).map(|t| t as f32).collect()],
            targets: vec![1; len * 3],
            len,
        }
    }

    #[test]
    fn crops_score_every_step_with_a_full_history() {
        let shape = CropShape {
            history: 4,
            len: 10,
        };
        let seqs = vec![prepared(57), prepared(6)];
        for rng in [None, Some(ModelRng::seed_from_u64(5))] {
            let mut rng = rng;
            let crops = plan_crops(&seqs, shape, rng.as_mut());
            let mut scored = [vec![0usize; 57], vec![0usize; 6]];
            for c in &crops {
                assert!(c.skip == 0 && c.start == 0 || c.skip == 4);
                for j in 0..shape.output_len(c.skip) {
                    let t = c.start + c.skip + j;
                    if t < seqs[c.seq].len {
                        scored[c.seq][t] += 1;
                    }
                }
            }
            for s in &scored {
                assert!(s.iter().all(|&n| (1..=2).contains(&n)), "{s:?}");
            }
        }
    }

    #[test]
    fn batches_hold_one_kind_and_targets_land_where_they_belong() {
        let shape = CropShape { history: 2, len: 3 };
        let seqs = vec![prepared(12)];
        let crops = plan_crops(&seqs, shape, None);
        let groups = batches(crops, 8, Some(&mut ModelRng::seed_from_u64(1)));
        for g in &groups {
            assert!(g.iter().all(|c| c.skip == g[0].skip));
        }
        let window = TargetWindow::new(1);
        let norm = Normalization::identity(1);
        let crop = Crop {
            seq: 0,
            start: 8,
            skip: 2,
        };
        let b = make_batch(&seqs, &[crop], shape, window, 3, &norm, None);
        assert_eq!((b.input_len, b.output_len), (5, 3));
        // Inputs 8..12 then one zero past the end.
        assert_eq!(b.x, vec![8.0, 9.0, 10.0, 11.0, 0.0]);
        // Steps 10 and 11 exist (3 offsets each, class 1); step 12 does not.
        assert_eq!(b.count, 6);
        // [step][offset]: every offset of steps 10 and 11 is class 1.
        assert_eq!(b.targets, vec![1, 1, 1, 1, 1, 1, -1, -1, -1]);
    }
}
