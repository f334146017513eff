//! Signal processing for import: band-limited resampling and the thigh-angle fusion filter.
//!
//! Resampling evaluates a Blackman-windowed sinc kernel at every output instant. The kernel's
//! cutoff sits below the lower of the two Nyquist frequencies, so content that the output rate
//! cannot represent is removed before it can alias. Weights are renormalised per output sample,
//! which keeps the DC gain exactly one and handles the sequence edges without padding artefacts.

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
}
