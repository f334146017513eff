//! Per-feature input normalisation, fitted on the training users only and stored with the model.
//!
//! Every network sees `(x − mean) / std` per feature. The statistics come from the sequences the
//! model is fitted on (never the validation or test users), are written into the artifact's
//! `config.json`, and are applied again by batch prediction and by the streaming runtime, so the
//! three paths see the same numbers.

use gaitcast_data::Sequence;
use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};

/// Below this standard deviation a feature is treated as constant and only centred.
const MIN_STD: f64 = 1e-6;

/// Mean and standard deviation per input feature, in the model's feature order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Normalization {
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
}

impl Normalization {
    /// The identity: mean 0, std 1 for `n` features.
    pub fn identity(n: usize) -> Self {
        Self {
            mean: vec![0.0; n],
            std: vec![1.0; n],
        }
    }

    /// Fits mean and (population) standard deviation of the named features over every sample of
    /// `seqs`. Accumulates in f64 so long recordings do not lose precision.
    pub fn fit(seqs: &[&Sequence], features: &[String]) -> Result<Self> {
        let n = features.len();
        let mut sum = vec![0f64; n];
        let mut sum_sq = vec![0f64; n];
        let mut count = 0usize;
        for seq in seqs {
            let cols = select_columns(seq, features)?;
            for (f, col) in cols.iter().enumerate() {
                for &v in col.iter() {
                    let v = f64::from(v);
                    sum[f] += v;
                    sum_sq[f] += v * v;
                }
            }
            count += seq.len();
        }
        if count == 0 {
            return Err(ModelError::Training(
                "cannot fit the input normalisation on zero samples".to_string(),
            ));
        }
        let c = count as f64;
        let mut mean = Vec::with_capacity(n);
        let mut std = Vec::with_capacity(n);
        for f in 0..n {
            let m = sum[f] / c;
            let var = (sum_sq[f] / c - m * m).max(0.0);
            let s = var.sqrt();
            if !m.is_finite() || !s.is_finite() {
                return Err(ModelError::Training(format!(
                    "feature {} has non-finite values",
                    features[f]
                )));
            }
            mean.push(m as f32);
            std.push(if s < MIN_STD { 1.0 } else { s as f32 });
        }
        Ok(Self { mean, std })
    }

    /// Number of features.
    pub fn len(&self) -> usize {
        self.mean.len()
    }

    pub fn is_empty(&self) -> bool {
        self.mean.is_empty()
    }

    /// Checks the shape and values: equal lengths, finite means, positive finite deviations.
    pub fn check(&self) -> Result<()> {
        if self.mean.len() != self.std.len() {
            return Err(ModelError::Config(format!(
                "normalisation has {} means but {} standard deviations",
                self.mean.len(),
                self.std.len()
            )));
        }
        if self.mean.iter().any(|m| !m.is_finite())
            || self.std.iter().any(|s| !s.is_finite() || *s <= 0.0)
        {
            return Err(ModelError::Config(
                "normalisation needs finite means and positive finite standard deviations"
                    .to_string(),
            ));
        }
        Ok(())
    }

    /// Normalises one value of feature `f`.
    #[inline]
    pub fn apply(&self, f: usize, value: f32) -> f32 {
        (value - self.mean[f]) / self.std[f]
    }
}

/// The columns of `seq` named by `features`, in that order.
pub fn select_columns<'a>(seq: &'a Sequence, features: &[String]) -> Result<Vec<&'a [f32]>> {
    features
        .iter()
        .map(|name| {
            seq.feature(name).ok_or_else(|| {
                ModelError::Input(format!(
                    "sequence {} has no feature {name} (it has {})",
                    seq.id,
                    seq.feature_names.join(", ")
                ))
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use gaitcast_data::{Label, UserId};

    fn seq(values: Vec<f32>, constant: f32) -> Sequence {
        let n = values.len();
        Sequence {
            id: "s".to_string(),
            user: UserId::new("u1").expect("valid id"),
            condition: "c".to_string(),
            rate_hz: 30.0,
            feature_names: vec!["a".to_string(), "b".to_string()],
            columns: vec![values, vec![constant; n]],
            labels: vec![Label::Excluded; n],
            activity: vec![0; n],
        }
    }

    #[test]
    fn fits_mean_and_std_and_guards_constant_features() {
        let s = seq(vec![1.0, 2.0, 3.0, 4.0], 7.0);
        let names = vec!["a".to_string(), "b".to_string()];
        let n = Normalization::fit(&[&s], &names).expect("fits");
        assert!((n.mean[0] - 2.5).abs() < 1e-6);
        assert!((n.std[0] - 1.25f32.sqrt()).abs() < 1e-6);
        assert_eq!((n.mean[1], n.std[1]), (7.0, 1.0));
        n.check().expect("valid");
        assert!(Normalization::fit(&[&s], &["zz".to_string()]).is_err());
    }
}
