//! The processing chain a conversion runs: zero-phase or causal resampling, smoothing and
//! differentiation, as [`ImportOptions::processing`] picks.

use super::{ACCEL_ONLY_ORDER, ImportOptions, Processing};
use crate::error::DataError;
use crate::signal;

/// The resampler, smoother and derivative of one processing chain.
pub(super) struct Chain<'a>(pub(super) &'a ImportOptions);

impl Chain<'_> {
    pub(super) fn resample(&self, x: &[f64]) -> Result<Vec<f64>, DataError> {
        let o = self.0;
        match o.processing {
            Processing::ZeroPhase => Ok(signal::resample(x, o.rate_in, o.rate_out)),
            Processing::Causal => signal::resample_causal(x, o.rate_in, o.rate_out),
        }
    }

    /// The accelerometer-only tilt's smoother at the source rate.
    pub(super) fn smooth(&self, x: &[f64]) -> Result<Vec<f64>, DataError> {
        let o = self.0;
        match o.processing {
            Processing::ZeroPhase => Ok(signal::lowpass(x, o.rate_in, o.accel_only_cutoff_hz)),
            Processing::Causal => {
                signal::lowpass_causal(x, o.rate_in, o.accel_only_cutoff_hz, ACCEL_ONLY_ORDER)
            }
        }
    }

    pub(super) fn derivative(&self, x: &[f64]) -> Vec<f64> {
        match self.0.processing {
            Processing::ZeroPhase => signal::derivative(x, self.0.rate_out),
            Processing::Causal => signal::derivative_backward(x, self.0.rate_out),
        }
    }
}
