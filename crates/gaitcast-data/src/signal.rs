//! Signal processing for import: band-limited resampling, the thigh-angle fusion filter, and
//! the choice between two chains ([`Processing`]).
//!
//! **Zero-phase** (a reference). Resampling evaluates a Blackman-windowed sinc kernel at every
//! output instant. The kernel's cutoff sits below the lower of the two Nyquist frequencies, so
//! content that the output rate cannot represent is removed before it can alias. Weights are
//! renormalised per output sample, which keeps the DC gain exactly one and handles the sequence
//! edges without padding artefacts. The kernel is centred: an output at time t reads inputs up
//! to 8 zero crossings (0.33 s at 30 Hz) after t, which no suit could.
//!
//! **Causal** (the default). A Butterworth low-pass run forwards only ([`CausalLowpass`]), then for each
//! output instant the latest filtered input ([`resample_causal`], streaming twin
//! [`CausalResampler`]), and backward differences ([`derivative_backward`]). Every output
//! depends on inputs at or before its time only; the cost is a group delay, measured in the
//! tests (30 ms for the 60 → 30 Hz resampler at 12 Hz cutoff, 74 ms for the 3 Hz second-order
//! smoother of the accelerometer-only tilt).
//!
//! The complementary filter is causal in both chains.

use crate::error::DataError;
use std::f64::consts::PI;

/// Half-width of the resampling kernel, in zero crossings of the sinc at the cutoff frequency.
/// Eight crossings give about 70 dB of stop-band rejection with a Blackman window.
const KERNEL_ZERO_CROSSINGS: f64 = 8.0;

/// Fraction of the output Nyquist frequency kept by the anti-aliasing filter.
pub const ANTI_ALIAS_FRACTION: f64 = 0.8;

fn sinc(x: f64) -> f64 {
    if x.abs() < 1e-12 {
        1.0
    } else {
        (PI * x).sin() / (PI * x)
    }
}

fn blackman(u: f64) -> f64 {
    // u in [-1, 1]; zero outside.
    if u.abs() >= 1.0 {
        return 0.0;
    }
    0.42 + 0.5 * (PI * u).cos() + 0.08 * (2.0 * PI * u).cos()
}

/// Evaluates the low-pass windowed-sinc filter with cutoff `cutoff_hz` on `x` (sampled at
/// `rate_in`) at the fractional input positions `positions` (in input samples).
fn filter_at(
    x: &[f64],
    rate_in: f64,
    cutoff_hz: f64,
    positions: impl Iterator<Item = f64>,
) -> Vec<f64> {
    let fc = cutoff_hz / rate_in; // cycles per input sample
    let half = KERNEL_ZERO_CROSSINGS / (2.0 * fc); // kernel half-width in input samples
    let n = x.len() as isize;
    positions
        .map(|pos| {
            let lo = ((pos - half).ceil() as isize).max(0);
            let hi = ((pos + half).floor() as isize).min(n - 1);
            let mut acc = 0.0;
            let mut wsum = 0.0;
            for i in lo..=hi {
                let d = pos - i as f64;
                let w = 2.0 * fc * sinc(2.0 * fc * d) * blackman(d / half);
                acc += w * x[i as usize];
                wsum += w;
            }
            if wsum.abs() > 1e-12 { acc / wsum } else { 0.0 }
        })
        .collect()
}

/// Number of output samples when resampling `n` input samples from `rate_in` to `rate_out`:
/// every output instant `i / rate_out` that falls inside the input's time span.
pub fn resampled_len(n: usize, rate_in: f64, rate_out: f64) -> usize {
    if n == 0 {
        return 0;
    }
    (((n - 1) as f64) * rate_out / rate_in).floor() as usize + 1
}

/// Resamples `x` from `rate_in` to `rate_out` with an anti-aliasing low-pass at
/// [`ANTI_ALIAS_FRACTION`] of the lower Nyquist frequency. Output sample `i` is at time
/// `i / rate_out`, the input's first sample at time 0.
pub fn resample(x: &[f64], rate_in: f64, rate_out: f64) -> Vec<f64> {
    let cutoff = ANTI_ALIAS_FRACTION * 0.5 * rate_in.min(rate_out);
    let m = resampled_len(x.len(), rate_in, rate_out);
    let step = rate_in / rate_out;
    filter_at(x, rate_in, cutoff, (0..m).map(|i| i as f64 * step))
}

/// Zero-phase low-pass of `x` (sampled at `rate`) with cutoff `cutoff_hz`.
pub fn lowpass(x: &[f64], rate: f64, cutoff_hz: f64) -> Vec<f64> {
    filter_at(x, rate, cutoff_hz, (0..x.len()).map(|i| i as f64))
}

/// Picks, for every output instant, the input sample nearest in time: how labels are resampled
/// (a label cannot be interpolated).
pub fn nearest_indices(n: usize, rate_in: f64, rate_out: f64) -> Vec<usize> {
    let m = resampled_len(n, rate_in, rate_out);
    (0..m)
        .map(|i| ((i as f64 * rate_in / rate_out).round() as usize).min(n.saturating_sub(1)))
        .collect()
}

/// Central-difference derivative (one-sided at the ends), in units per second.
pub fn derivative(x: &[f64], rate: f64) -> Vec<f64> {
    let n = x.len();
    (0..n)
        .map(|i| match n {
            0 | 1 => 0.0,
            _ if i == 0 => (x[1] - x[0]) * rate,
            _ if i == n - 1 => (x[n - 1] - x[n - 2]) * rate,
            _ => (x[i + 1] - x[i - 1]) * rate * 0.5,
        })
        .collect()
}

/// Which signal chain the importer runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Processing {
    /// Centred windowed-sinc resampling and low-pass ([`resample`], [`lowpass`]), central
    /// differences: no delay, but each output looks up to 0.33 s ahead. A reference; every
    /// dataset imported before the causal chain existed was made with it.
    ZeroPhase,
    /// One-sided filters ([`resample_causal`], [`lowpass_causal`], [`derivative_backward`]):
    /// each output depends only on input samples at or before its own time, as on a suit, at
    /// the price of a group delay (about 30 ms for the resampler). The default.
    #[default]
    Causal,
}

impl Processing {
    /// The name recorded in a manifest's source settings.
    pub fn name(self) -> &'static str {
        match self {
            Processing::ZeroPhase => "zero-phase",
            Processing::Causal => "causal",
        }
    }
}

/// Order of the causal anti-alias filter. Four poles put the 20 Hz content that would fold onto
/// 10 Hz at 30 Hz about 30 dB down (bilinear transform at 60 Hz), for a 30 ms group delay.
pub const CAUSAL_ANTI_ALIAS_ORDER: usize = 4;

/// One second-order section, direct form II transposed, normalised so that `a0 = 1`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
}

/// A causal Butterworth low-pass as a cascade of biquads, run one sample at a time.
///
/// Designed by the bilinear transform with the cutoff prewarped, so the −3 dB point is exactly
/// at the cutoff; each section has unit DC gain. The state is primed on the first sample as if
/// the input had always been that value (scipy's `lfilter_zi` idea): the output starts at the
/// signal's level instead of ringing up from zero, and that uses nothing but the first sample.
#[derive(Debug, Clone)]
pub struct CausalLowpass {
    sections: Vec<Biquad>,
    state: Vec<[f64; 2]>,
    primed: bool,
}

impl CausalLowpass {
    /// A Butterworth low-pass of even `order` with cutoff `cutoff_hz` at `rate` Hz.
    pub fn butterworth(order: usize, cutoff_hz: f64, rate: f64) -> Result<Self, DataError> {
        if order == 0 || !order.is_multiple_of(2) {
            return Err(DataError::Config(format!(
                "causal low-pass: order {order}, expected an even order of at least 2"
            )));
        }
        if !(cutoff_hz > 0.0 && cutoff_hz < 0.5 * rate) {
            return Err(DataError::Config(format!(
                "causal low-pass: cutoff {cutoff_hz} Hz, expected between 0 and the Nyquist \
                 frequency {} Hz",
                0.5 * rate
            )));
        }
        let k = (PI * cutoff_hz / rate).tan();
        let sections = (0..order / 2)
            .map(|s| {
                // The analogue Butterworth's pole pairs: Q = 1 / (2 cos((2s + 1) π / (2n))).
                let q = 1.0 / (2.0 * ((2 * s + 1) as f64 * PI / (2 * order) as f64).cos());
                let norm = 1.0 / (1.0 + k / q + k * k);
                let b0 = k * k * norm;
                Biquad {
                    b: [b0, 2.0 * b0, b0],
                    a: [2.0 * (k * k - 1.0) * norm, (1.0 - k / q + k * k) * norm],
                }
            })
            .collect::<Vec<_>>();
        Ok(Self {
            state: vec![[0.0; 2]; sections.len()],
            sections,
            primed: false,
        })
    }

    /// Filters one sample.
    pub fn step(&mut self, x: f64) -> f64 {
        if !self.primed {
            // Steady state of a unit-DC-gain section under a constant input x.
            for (st, sec) in self.state.iter_mut().zip(&self.sections) {
                *st = [(1.0 - sec.b[0]) * x, (sec.b[2] - sec.a[1]) * x];
            }
            self.primed = true;
        }
        let mut v = x;
        for (st, sec) in self.state.iter_mut().zip(&self.sections) {
            let y = sec.b[0] * v + st[0];
            st[0] = sec.b[1] * v - sec.a[0] * y + st[1];
            st[1] = sec.b[2] * v - sec.a[1] * y;
            v = y;
        }
        v
    }
}

/// Causal low-pass of `x` (sampled at `rate`): a Butterworth of even `order` at `cutoff_hz`.
pub fn lowpass_causal(
    x: &[f64],
    rate: f64,
    cutoff_hz: f64,
    order: usize,
) -> Result<Vec<f64>, DataError> {
    let mut f = CausalLowpass::butterworth(order, cutoff_hz, rate)?;
    Ok(x.iter().map(|&v| f.step(v)).collect())
}

/// The input sample that causal output `i` takes: the latest one at or before its time
/// `i / rate_out` (the small epsilon keeps exact multiples, such as 2i at 60 → 30 Hz, exact).
fn causal_source(i: usize, step: f64) -> usize {
    (i as f64 * step + 1e-9).floor() as usize
}

fn check_rates(rate_in: f64, rate_out: f64) -> Result<(), DataError> {
    if !(rate_out > 0.0 && rate_out <= rate_in) {
        return Err(DataError::Config(format!(
            "causal resampling from {rate_in} Hz to {rate_out} Hz: only downsampling (or the \
             same rate) is supported"
        )));
    }
    Ok(())
}

/// Causal resampling from `rate_in` to `rate_out` (≤ `rate_in`): a Butterworth low-pass of
/// order [`CAUSAL_ANTI_ALIAS_ORDER`] at [`ANTI_ALIAS_FRACTION`] of the output Nyquist frequency
/// (12 Hz for 30 Hz), then for every output instant `i / rate_out` the latest filtered sample at
/// or before it. Output `i` thus depends only on inputs at times ≤ `i / rate_out`. The length is
/// [`resampled_len`], as for [`resample`].
///
/// Group delay: measured 30.0 ms at 1 Hz for 60 → 30 Hz (test
/// `causal_resampler_group_delay_is_the_filters`), the analogue prototype's
/// 2.613 / (2π f'c) with f'c the prewarped cutoff; the zero-phase resampler has none. A
/// non-integer rate ratio adds up to one input sample of hold on top.
pub fn resample_causal(x: &[f64], rate_in: f64, rate_out: f64) -> Result<Vec<f64>, DataError> {
    check_rates(rate_in, rate_out)?;
    let cutoff = ANTI_ALIAS_FRACTION * 0.5 * rate_out;
    let filtered = lowpass_causal(x, rate_in, cutoff, CAUSAL_ANTI_ALIAS_ORDER)?;
    let step = rate_in / rate_out;
    let m = resampled_len(x.len(), rate_in, rate_out);
    Ok((0..m)
        .map(|i| filtered[causal_source(i, step).min(x.len() - 1)])
        .collect())
}

/// The streaming form of [`resample_causal`]: fed one input sample at a time, it returns an
/// output whenever an output instant has been reached, bit-identical to the batch form.
#[derive(Debug, Clone)]
pub struct CausalResampler {
    filter: CausalLowpass,
    step: f64,
    /// Input samples seen.
    n_in: usize,
    /// Outputs emitted.
    n_out: usize,
    /// The filtered value of the latest input.
    last: f64,
}

impl CausalResampler {
    pub fn new(rate_in: f64, rate_out: f64) -> Result<Self, DataError> {
        check_rates(rate_in, rate_out)?;
        Ok(Self {
            filter: CausalLowpass::butterworth(
                CAUSAL_ANTI_ALIAS_ORDER,
                ANTI_ALIAS_FRACTION * 0.5 * rate_out,
                rate_in,
            )?,
            step: rate_in / rate_out,
            n_in: 0,
            n_out: 0,
            last: 0.0,
        })
    }

    /// Feeds input sample number `n_in` (time `n_in / rate_in`). Returns the output whose
    /// instant lies in (previous input's time, this input's time], if any; with
    /// `rate_out ≤ rate_in` there is at most one. Its value is the filtered latest input at or
    /// before that instant: this input's when the instant is exactly its time, else the
    /// previous one's (a non-integer rate ratio).
    pub fn push(&mut self, x: f64) -> Option<f64> {
        let previous = self.last;
        self.last = self.filter.step(x);
        let k = self.n_in;
        self.n_in += 1;
        // Output n_out is due once its instant n_out * step is no later than input k's time.
        if self.n_out as f64 * self.step > k as f64 + 1e-9 {
            return None;
        }
        let source = causal_source(self.n_out, self.step);
        self.n_out += 1;
        Some(if source == k { self.last } else { previous })
    }
}

/// Backward-difference derivative in units per second: `(x[i] − x[i−1]) · rate`, 0 at the first
/// sample. Causal, with half a sample of delay (16.7 ms at 30 Hz).
pub fn derivative_backward(x: &[f64], rate: f64) -> Vec<f64> {
    (0..x.len())
        .map(|i| {
            if i == 0 {
                0.0
            } else {
                (x[i] - x[i - 1]) * rate
            }
        })
        .collect()
}

/// Complementary filter: integrates the angular rate `gyro_dps` (deg/s) and pulls the result
/// towards the accelerometer tilt `tilt_deg` with weight `1 − alpha` per sample. The gyroscope
/// carries the fast motion, the accelerometer fixes the drift.
pub fn complementary(tilt_deg: &[f64], gyro_dps: &[f64], rate: f64, alpha: f64) -> Vec<f64> {
    let dt = 1.0 / rate;
    let mut out = Vec::with_capacity(tilt_deg.len());
    let mut angle = tilt_deg.first().copied().unwrap_or(0.0);
    for (k, (&tilt, &w)) in tilt_deg.iter().zip(gyro_dps).enumerate() {
        if k > 0 {
            angle = alpha * (angle + w * dt) + (1.0 - alpha) * tilt;
        }
        out.push(angle);
    }
    out
}

/// Tilt of the sensor in the plane of two accelerometer axes, in degrees: `atan2(a, −b)`, zero
/// when gravity lies along −b (the thigh's long axis when standing).
pub fn tilt_deg(a: &[f64], b: &[f64]) -> Vec<f64> {
    a.iter()
        .zip(b)
        .map(|(&a, &b)| a.atan2(-b).to_degrees())
        .collect()
}

/// Pearson correlation of two equally long slices (0 where either is constant).
pub fn correlation(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len().min(y.len());
    if n < 2 {
        return 0.0;
    }
    let mx = x[..n].iter().sum::<f64>() / n as f64;
    let my = y[..n].iter().sum::<f64>() / n as f64;
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for i in 0..n {
        let (dx, dy) = (x[i] - mx, y[i] - my);
        sxy += dx * dy;
        sxx += dx * dx;
        syy += dy * dy;
    }
    if sxx <= 0.0 || syy <= 0.0 {
        0.0
    } else {
        sxy / (sxx * syy).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sine(freq: f64, rate: f64, n: usize, phase: f64) -> Vec<f64> {
        (0..n)
            .map(|i| (2.0 * PI * freq * i as f64 / rate + phase).sin())
            .collect()
    }

    /// Amplitude and phase of `x` at `freq` by projection on sine and cosine, over the interior
    /// (edges excluded, where the kernel is truncated).
    fn project(x: &[f64], freq: f64, rate: f64, skip: usize) -> (f64, f64) {
        let (mut s, mut c) = (0.0, 0.0);
        let body = &x[skip..x.len() - skip];
        for (j, v) in body.iter().enumerate() {
            let t = (j + skip) as f64 / rate;
            s += v * (2.0 * PI * freq * t).sin();
            c += v * (2.0 * PI * freq * t).cos();
        }
        let n = body.len() as f64;
        let amp = 2.0 * (s * s + c * c).sqrt() / n;
        (amp, c.atan2(s))
    }

    #[test]
    fn resampling_keeps_amplitude_and_phase_in_band() {
        // 2 Hz at 60 Hz, an integer number of periods in the analysed span.
        let x = sine(2.0, 60.0, 1200, 0.7);
        let y = resample(&x, 60.0, 30.0);
        assert_eq!(y.len(), 600);
        let (amp, phase) = project(&y, 2.0, 30.0, 30);
        assert!((amp - 1.0).abs() < 0.01, "amplitude {amp}");
        assert!((phase - 0.7).abs() < 0.01, "phase {phase}");
    }

    #[test]
    fn resampling_removes_content_above_the_new_nyquist() {
        // 20 Hz is representable at 60 Hz but would alias to 10 Hz at 30 Hz.
        let x = sine(20.0, 60.0, 1200, 0.0);
        let y = resample(&x, 60.0, 30.0);
        let (alias, _) = project(&y, 10.0, 30.0, 30);
        let rms = (y[30..570].iter().map(|v| v * v).sum::<f64>() / 540.0).sqrt();
        assert!(alias < 0.01, "aliased amplitude {alias}");
        assert!(rms < 0.01, "residual rms {rms}");
        // Plain decimation, the naive alternative, keeps the alias at full strength.
        let naive: Vec<f64> = x.iter().step_by(2).copied().collect();
        let (naive_alias, _) = project(&naive, 10.0, 30.0, 30);
        assert!(naive_alias > 0.9, "naive alias {naive_alias}");
    }

    #[test]
    fn resampling_handles_non_integer_ratios_and_constants() {
        let x = vec![3.5; 588];
        let y = resample(&x, 58.8, 30.0);
        assert_eq!(y.len(), resampled_len(588, 58.8, 30.0));
        assert!(y.iter().all(|v| (v - 3.5).abs() < 1e-9));
        let s = sine(1.5, 58.8, 5880, 0.3);
        let r = resample(&s, 58.8, 30.0);
        let (amp, phase) = project(&r, 1.5, 30.0, 30);
        assert!(
            (amp - 1.0).abs() < 0.01 && (phase - 0.3).abs() < 0.02,
            "{amp} {phase}"
        );
    }

    #[test]
    fn nearest_indices_follow_time() {
        assert_eq!(nearest_indices(7, 60.0, 30.0), vec![0, 2, 4, 6]);
        assert!(nearest_indices(0, 60.0, 30.0).is_empty());
    }

    #[test]
    fn complementary_filter_tracks_gyro_and_corrects_drift() {
        // True angle: 20° sine at 1 Hz. Gyro: its derivative plus a 5 °/s bias. Tilt: the true
        // angle (the accelerometer is slow but unbiased).
        let rate = 60.0;
        let n = 1200;
        let truth: Vec<f64> = (0..n)
            .map(|i| 20.0 * (2.0 * PI * i as f64 / rate).sin())
            .collect();
        let gyro: Vec<f64> = derivative(&truth, rate).iter().map(|w| w + 5.0).collect();
        let fused = complementary(&truth, &gyro, rate, 0.98);
        let err = fused[600..]
            .iter()
            .zip(&truth[600..])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        // The filter's steady-state offset from a rate bias b is b·dt·α/(1−α) = 4.1° here, plus
        // a little lag; pure integration would have drifted by 5 °/s × 20 s = 100°.
        assert!(err < 8.0, "max error {err}");
        let pure: f64 = gyro.iter().sum::<f64>() / rate;
        assert!(pure > 90.0, "pure integration {pure}");
    }

    #[test]
    fn derivative_of_a_ramp_is_its_slope() {
        let x: Vec<f64> = (0..10).map(|i| 2.0 * i as f64).collect();
        assert!(derivative(&x, 30.0).iter().all(|d| (d - 60.0).abs() < 1e-9));
    }

    /// A deterministic broadband test signal: a few incommensurate sines.
    fn wiggle(n: usize, rate: f64) -> Vec<f64> {
        (0..n)
            .map(|i| {
                let t = i as f64 / rate;
                (2.0 * PI * 0.9 * t).sin() * 20.0
                    + (2.0 * PI * 3.7 * t + 0.4).sin() * 5.0
                    + (2.0 * PI * 17.3 * t).sin()
            })
            .collect()
    }

    #[test]
    fn causal_streaming_equals_batch() {
        for rate_in in [60.0, 58.8, 30.0] {
            let x = wiggle(1001, rate_in);
            let batch = resample_causal(&x, rate_in, 30.0).expect("valid rates");
            assert_eq!(batch.len(), resampled_len(x.len(), rate_in, 30.0));
            let mut s = CausalResampler::new(rate_in, 30.0).expect("valid rates");
            let stream: Vec<f64> = x.iter().filter_map(|&v| s.push(v)).collect();
            // Bit-identical: the same operations in the same order.
            assert_eq!(stream, batch, "rate_in {rate_in}");
        }
    }

    /// The analogue Butterworth's group delay at DC, 1/ω'c · Σ 1/Q over its sections, with the
    /// cutoff prewarped as the bilinear transform does.
    fn butterworth_dc_delay_s(order: usize, cutoff_hz: f64, rate: f64) -> f64 {
        let wc = 2.0 * rate * (PI * cutoff_hz / rate).tan();
        (0..order / 2)
            .map(|s| 2.0 * ((2 * s + 1) as f64 * PI / (2 * order) as f64).cos())
            .sum::<f64>()
            / wc
    }

    /// Delay (s) of a sinusoid of `freq` between `x` and `y` (both at `rate`), by projection.
    fn delay_s(x: &[f64], y: &[f64], freq: f64, rate: f64, skip: usize) -> (f64, f64) {
        let (ax, px) = project(x, freq, rate, skip);
        let (ay, py) = project(y, freq, rate, skip);
        let mut lag = px - py;
        while lag < -PI {
            lag += 2.0 * PI;
        }
        (lag / (2.0 * PI * freq), ay / ax)
    }

    #[test]
    fn causal_resampler_group_delay_is_the_filters() {
        // 1 Hz at 60 Hz over 40 s; the first 2 s (the filter's start) left out.
        let x = sine(1.0, 60.0, 2400, 0.3);
        let y = resample_causal(&x, 60.0, 30.0).expect("valid rates");
        let reference = sine(1.0, 30.0, 1200, 0.3);
        let (delay, gain) = delay_s(&reference, &y, 1.0, 30.0, 60);
        let expected = butterworth_dc_delay_s(CAUSAL_ANTI_ALIAS_ORDER, 12.0, 60.0);
        println!(
            "causal resampler 60 -> 30 Hz: delay {:.1} ms at 1 Hz (analogue prototype at DC \
             {:.1} ms), gain {gain:.4}",
            delay * 1e3,
            expected * 1e3
        );
        assert!((gain - 1.0).abs() < 0.01, "gain {gain}");
        assert!(
            (delay - expected).abs() < 1.5e-3,
            "delay {delay} s, expected about {expected} s"
        );
        // The zero-phase resampler has none.
        let z = resample(&x, 60.0, 30.0);
        let (zdelay, _) = delay_s(&reference, &z, 1.0, 30.0, 60);
        assert!(zdelay.abs() < 2e-4, "zero-phase delay {zdelay}");
        // A step crosses half its height about that late.
        let step: Vec<f64> = (0..240).map(|i| if i < 120 { 0.0 } else { 1.0 }).collect();
        let ys = resample_causal(&step, 60.0, 30.0).expect("valid rates");
        let half = ys.iter().position(|&v| v >= 0.5).expect("step rises") as f64 / 30.0;
        let step_delay = half - 2.0;
        println!("step: half height after {:.1} ms", step_delay * 1e3);
        assert!((0.0..0.07).contains(&step_delay), "step delay {step_delay}");
    }

    #[test]
    fn causal_tilt_smoother_delay_and_cutoff() {
        let order = 2;
        let x = sine(0.2, 60.0, 6000, 0.0);
        let y = lowpass_causal(&x, 60.0, 3.0, order).expect("valid filter");
        let (delay, gain) = delay_s(&x, &y, 0.2, 60.0, 600);
        let expected = butterworth_dc_delay_s(order, 3.0, 60.0);
        println!(
            "causal 3 Hz order-{order} smoother: delay {:.1} ms at 0.2 Hz (prototype {:.1} ms)",
            delay * 1e3,
            expected * 1e3
        );
        assert!((gain - 1.0).abs() < 0.01, "gain {gain}");
        assert!((delay - expected).abs() < 1.5e-3, "delay {delay}");
        // Butterworth: −3 dB exactly at the cutoff, for either order.
        for order in [2, 4] {
            let x = sine(12.0, 60.0, 6000, 0.0);
            let y = lowpass_causal(&x, 60.0, 12.0, order).expect("valid filter");
            let (amp, _) = project(&y, 12.0, 60.0, 600);
            assert!(
                (amp - 0.5f64.sqrt()).abs() < 0.01,
                "order {order}: gain {amp} at the cutoff"
            );
        }
    }

    #[test]
    fn causal_resampling_removes_content_above_the_new_nyquist() {
        let x = sine(20.0, 60.0, 1200, 0.0);
        let y = resample_causal(&x, 60.0, 30.0).expect("valid rates");
        let (alias, _) = project(&y, 10.0, 30.0, 60);
        // Four poles at 12 Hz, bilinear at 60 Hz: |H(20 Hz)| = 1/sqrt(1 + r^8) with
        // r = tan(π·20/60)/tan(π·12/60).
        let r = (PI / 3.0).tan() / (PI * 0.2).tan();
        let expected = 1.0 / (1.0 + r.powi(8)).sqrt();
        assert!(expected < 0.04, "{expected}");
        assert!(
            (alias - expected).abs() < 0.005,
            "aliased amplitude {alias}, expected {expected}"
        );
    }

    #[test]
    fn causal_outputs_ignore_the_future_and_zero_phase_ones_do_not() {
        let x = wiggle(600, 60.0);
        let rate_out = 30.0;
        let step = 60.0 / rate_out;
        for t in [100usize, 301, 450] {
            // Perturb every input sample after input t.
            let mut p = x.clone();
            for v in &mut p[t + 1..] {
                *v += 50.0;
            }
            let (a, b) = (
                resample_causal(&x, 60.0, rate_out).expect("rates"),
                resample_causal(&p, 60.0, rate_out).expect("rates"),
            );
            let (za, zb) = (resample(&x, 60.0, rate_out), resample(&p, 60.0, rate_out));
            let mut zero_phase_changed = 0;
            for i in 0..a.len() {
                let time_in = i as f64 * step;
                if time_in <= t as f64 {
                    assert_eq!(a[i].to_bits(), b[i].to_bits(), "causal output {i}, t {t}");
                    if za[i] != zb[i] {
                        zero_phase_changed += 1;
                    }
                } else if time_in >= (t + 1) as f64 {
                    assert_ne!(a[i], b[i], "output {i} after the change must see it");
                }
            }
            // The centred kernel reaches 20 input samples ahead: the 10 outputs before t see
            // the change.
            assert!(
                zero_phase_changed >= 9,
                "zero-phase outputs before t changed: {zero_phase_changed}"
            );
            let (la, lb) = (
                lowpass_causal(&x, 60.0, 3.0, 2).expect("filter"),
                lowpass_causal(&p, 60.0, 3.0, 2).expect("filter"),
            );
            assert_eq!(la[..=t], lb[..=t]);
            let (da, db) = (
                derivative_backward(&la, 60.0),
                derivative_backward(&lb, 60.0),
            );
            assert_eq!(da[..=t], db[..=t]);
            assert_ne!(derivative(&la, 60.0)[t], derivative(&lb, 60.0)[t]);
        }
    }

    #[test]
    fn backward_derivative_of_a_ramp_is_its_slope() {
        let x: Vec<f64> = (0..10).map(|i| 2.0 * i as f64).collect();
        let d = derivative_backward(&x, 30.0);
        assert_eq!(d[0], 0.0);
        assert!(d[1..].iter().all(|v| (v - 60.0).abs() < 1e-9), "{d:?}");
    }

    #[test]
    fn causal_filter_starts_at_the_signal_level() {
        // Primed on the first sample: a constant passes unchanged from the start.
        let y = lowpass_causal(&[7.25; 50], 60.0, 3.0, 4).expect("filter");
        assert!(y.iter().all(|v| (v - 7.25).abs() < 1e-9), "{y:?}");
    }

    #[test]
    fn causal_filter_and_resampler_refuse_bad_settings() {
        for (order, cutoff) in [(3, 5.0), (0, 5.0), (2, 30.0), (2, 0.0)] {
            match CausalLowpass::butterworth(order, cutoff, 60.0) {
                Err(DataError::Config(m)) => assert!(m.contains("causal low-pass"), "{m}"),
                other => panic!("order {order}, cutoff {cutoff}: {other:?}"),
            }
        }
        assert!(matches!(
            CausalResampler::new(30.0, 60.0),
            Err(DataError::Config(_))
        ));
        assert!(resample_causal(&[1.0], 30.0, 60.0).is_err());
    }
}
