//! Current-step estimation: one walking mode per step, from the model's target window.
//!
//! At every sample `k` the TCN emits the class probabilities of the whole target window, offsets
//! `−N ..= N` around `k`. When the gait-phase estimator detects a T2 at sample `k`, the paper's
//! *Current Step Estimation* block averages the probabilities emitted at `k` over the offsets
//! that cover the step, from `T1 − k` (in the past) to `T3 − k` (in the future, T3 being the
//! predicted end of swing), and takes the class with the highest mean. Offsets outside the
//! target window are dropped (the paper's footnote: "if T1 or T3 fall outside the target
//! window, we consider only the data included within it").
//!
//! Probabilities here are always in the canonical class order [`Class::ALL`] (SA, LG, SD).

use gaitcast_data::Class;

use crate::error::{Result, SuitError};

/// The classification of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepEstimate {
    /// The class of the highest mean probability (ties: the first in [`Class::ALL`]).
    pub class: Class,
    /// Mean probabilities over the offsets used, in [`Class::ALL`] order.
    pub probs: [f32; 3],
    /// The offsets averaged, after clipping to `−N ..= N`.
    pub first_offset: i64,
    pub last_offset: i64,
}

/// The class of the largest value (ties and NaNs: the first in [`Class::ALL`]).
pub fn argmax(probs: &[f32; 3]) -> Class {
    let mut best = 0;
    for i in 1..3 {
        if probs[i] > probs[best] {
            best = i;
        }
    }
    Class::ALL[best]
}

/// The probabilities of offset `offset` (in `−N ..= N`) of a window `[2N+1][3]`.
pub fn probs_at(window: &[f32], half: usize, offset: i64) -> Result<[f32; 3]> {
    check_window(window, half)?;
    let row = offset + half as i64;
    if row < 0 || row > 2 * half as i64 {
        return Err(SuitError::Input(format!(
            "offset {offset} is outside the target window ±{half}"
        )));
    }
    let r = row as usize * 3;
    Ok([window[r], window[r + 1], window[r + 2]])
}

/// Averages the window `[2N+1][3]` (offsets −N first) over the offsets `from ..= to`, clipped to
/// `−N ..= N`; `None` when nothing of that range lies in the window.
pub fn average_window(
    window: &[f32],
    half: usize,
    from: i64,
    to: i64,
) -> Result<Option<StepEstimate>> {
    check_window(window, half)?;
    let n = half as i64;
    let (lo, hi) = (from.max(-n), to.min(n));
    if lo > hi {
        return Ok(None);
    }
    let mut sum = [0f64; 3];
    for offset in lo..=hi {
        let r = (offset + n) as usize * 3;
        for (c, s) in sum.iter_mut().enumerate() {
            *s += f64::from(window[r + c]);
        }
    }
    let count = (hi - lo + 1) as f64;
    let probs = sum.map(|s| (s / count) as f32);
    Ok(Some(StepEstimate {
        class: argmax(&probs),
        probs,
        first_offset: lo,
        last_offset: hi,
    }))
}

/// The paper's step estimate: the window emitted at sample `k` averaged over the offsets
/// `t1 − k ..= t3 − k` (sample indices), clipped to the window.
pub fn estimate_step(
    window: &[f32],
    half: usize,
    t1: u64,
    t3: u64,
    k: u64,
) -> Result<Option<StepEstimate>> {
    if t1 > t3 {
        return Err(SuitError::Input(format!(
            "a step runs from T1 to T3, got T1 {t1} after T3 {t3}"
        )));
    }
    let offset = |t: u64| t as i128 - k as i128;
    let clamp = |o: i128| o.clamp(i64::MIN as i128, i64::MAX as i128) as i64;
    average_window(window, half, clamp(offset(t1)), clamp(offset(t3)))
}

fn check_window(window: &[f32], half: usize) -> Result<()> {
    let want = (2 * half + 1) * 3;
    if window.len() != want {
        return Err(SuitError::Input(format!(
            "a target window of ±{half} offsets and 3 classes has {want} values, got {}",
            window.len()
        )));
    }
    Ok(())
}

#[cfg(test)]
mod suit_tests {
    use super::*;

    /// A window of ±`half` whose row at offset `o` is `f(o)`.
    fn window(half: usize, f: impl Fn(i64) -> [f32; 3]) -> Vec<f32> {
        (-(half as i64)..=half as i64).flat_map(f).collect()
    }

    #[test]
    fn step_average_over_the_step_span() {
        // SA in the past, SD from offset +1: a step from −2 to +1 averages 3 SA rows and 1 SD.
        let w = window(5, |o| {
            if o <= 0 {
                [1.0, 0.0, 0.0]
            } else {
                [0.0, 0.0, 1.0]
            }
        });
        let e = average_window(&w, 5, -2, 1)
            .expect("shape")
            .expect("in window");
        assert_eq!(e.class, Class::SA);
        assert_eq!(e.probs, [0.75, 0.0, 0.25]);
        assert_eq!((e.first_offset, e.last_offset), (-2, 1));
        // From −1 to +3: 2 SA, 3 SD.
        let e = average_window(&w, 5, -1, 3)
            .expect("shape")
            .expect("in window");
        assert_eq!(e.class, Class::SD);
        assert!((e.probs[2] - 0.6).abs() < 1e-6);
    }

    #[test]
    fn step_average_clips_to_the_window_edges() {
        // Rows: SA at −3 only, LG elsewhere, SD at +3 only.
        let w = window(3, |o| match o {
            -3 => [1.0, 0.0, 0.0],
            3 => [0.0, 0.0, 1.0],
            _ => [0.0, 1.0, 0.0],
        });
        // T1 30 samples back, T3 20 ahead: clipped to the whole window, 7 rows.
        let e = estimate_step(&w, 3, 70, 120, 100)
            .expect("shape")
            .expect("in window");
        assert_eq!((e.first_offset, e.last_offset), (-3, 3));
        assert!((e.probs[0] - 1.0 / 7.0).abs() < 1e-6);
        assert!((e.probs[1] - 5.0 / 7.0).abs() < 1e-6);
        assert_eq!(e.class, Class::LG);
        // T1 far back, T3 = k − 3: only the oldest row remains.
        let e = estimate_step(&w, 3, 0, 97, 100)
            .expect("shape")
            .expect("in window");
        assert_eq!((e.first_offset, e.last_offset), (-3, -3));
        assert_eq!(e.class, Class::SA);
        assert_eq!(e.probs, [1.0, 0.0, 0.0]);
        // The step ended before the window: nothing to average.
        assert_eq!(estimate_step(&w, 3, 0, 96, 100).expect("shape"), None);
        // T1 = k + 3 = T3: the newest row only (k is before the step, a case the pipeline never
        // has, but the arithmetic holds).
        let e = estimate_step(&w, 3, 103, 200, 100)
            .expect("shape")
            .expect("in window");
        assert_eq!((e.first_offset, e.last_offset), (3, 3));
        assert_eq!(e.class, Class::SD);
    }

    #[test]
    fn step_rejects_a_misshaped_window_and_a_reversed_step() {
        let w = vec![0.0; 10];
        assert!(average_window(&w, 3, 0, 0).is_err());
        assert!(probs_at(&w, 3, 0).is_err());
        let w = window(2, |_| [0.2, 0.5, 0.3]);
        assert!(estimate_step(&w, 2, 10, 5, 8).is_err());
        assert_eq!(probs_at(&w, 2, -2).expect("in window"), [0.2, 0.5, 0.3]);
        assert!(probs_at(&w, 2, 3).is_err());
        assert_eq!(argmax(&[0.3, 0.3, 0.3]), Class::SA);
        assert_eq!(argmax(&[0.1, 0.3, 0.6]), Class::SD);
    }
}
