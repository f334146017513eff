//! Timing pushes: the one per-push latency loop and summary the streaming benchmarks
//! (`gaitcast-models/benches/stream.rs`, `gaitcast-suit/benches/pipeline.rs`) and the suit's
//! latency example share, and the untrained paper-size TCN they time (latency does not depend
//! on the weights' values).
//!
//! ```
//! use gaitcast_models::stream::timing::{Latency, time_each};
//!
//! let mut sum = 0u64;
//! let latency: Latency = time_each(10, 1000, |k| sum += k as u64);
//! assert_eq!(latency.n, 1000);
//! assert!(latency.p50_us <= latency.p99_us && latency.p99_us <= latency.max_us);
//! ```

use std::time::Instant;

use gaitcast_data::Class;
use rand::SeedableRng;

use crate::ComputeDevice;
use crate::error::{ModelError, Result};
use crate::init::ModelRng;
use crate::model::{Architecture, ModelMeta, TrainedModel};
use crate::norm::Normalization;
use crate::tcn::TcnConfig;

/// Mean and order statistics of per-call times, in µs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Latency {
    pub n: usize,
    pub mean_us: f64,
    pub p50_us: f64,
    pub p99_us: f64,
    pub max_us: f64,
}

impl Latency {
    /// The summary of `times` (µs; sorted in place); `None` when there are none. Percentiles
    /// are nearest-rank: the smallest time that at least that share of the calls did not exceed.
    pub fn of_micros(times: &mut [f64]) -> Option<Self> {
        let n = times.len();
        let &max = times.iter().max_by(|a, b| a.total_cmp(b))?;
        times.sort_by(f64::total_cmp);
        let rank = |p: f64| times[((p * n as f64).ceil() as usize).clamp(1, n) - 1];
        Some(Self {
            n,
            mean_us: times.iter().sum::<f64>() / n as f64,
            p50_us: rank(0.50),
            p99_us: rank(0.99),
            max_us: max,
        })
    }

    /// `mean 2.41 µs, p50 2.30 µs, p99 3.90 µs, max 41.0 µs (n 20000)`.
    pub fn describe(&self) -> String {
        format!(
            "mean {:.2} µs, p50 {:.2} µs, p99 {:.2} µs, max {:.1} µs (n {})",
            self.mean_us, self.p50_us, self.p99_us, self.max_us, self.n
        )
    }
}

/// Calls `f(0..warmup)` untimed, then `f(warmup..warmup + n)` each timed alone (`n ≥ 1`). The
/// argument is the call's index, for picking the sample to push.
pub fn time_each(warmup: usize, n: usize, mut f: impl FnMut(usize)) -> Latency {
    side_by_side(warmup, 1, n, &mut [&mut f as &mut dyn FnMut(usize)])
        .pop()
        .expect("one summary per function")
}

/// Times `fs` side by side: after `warmup` untimed calls of each, `rounds` rounds in which
/// every function in turn makes `per_round` calls, each timed alone; one summary per function,
/// in order. Each function's calls get its own running index (warm-up included), for picking
/// the sample to push. Taking turns spreads a busy machine's load over all of them alike, so
/// their ratio means something where their absolute times do not.
pub fn side_by_side(
    warmup: usize,
    rounds: usize,
    per_round: usize,
    fs: &mut [&mut dyn FnMut(usize)],
) -> Vec<Latency> {
    let (rounds, per_round) = (rounds.max(1), per_round.max(1));
    for f in fs.iter_mut() {
        for k in 0..warmup {
            f(k);
        }
    }
    let mut times = vec![Vec::with_capacity(rounds * per_round); fs.len()];
    for round in 0..rounds {
        for (f, times) in fs.iter_mut().zip(&mut times) {
            let from = warmup + round * per_round;
            for k in from..from + per_round {
                let t = Instant::now();
                f(k);
                times.push(t.elapsed().as_secs_f64() * 1e6);
            }
        }
    }
    times
        .iter_mut()
        .map(|t| Latency::of_micros(t).expect("at least one timed call"))
        .collect()
}

/// The paper's TCN (channels 16, 32, 64, kernel 5, dilations 1, 2, 4, N = 60: the defaults of
/// [`TcnConfig`]) over `features`, freshly initialised from `seed`, inputs normalised with
/// `normalization` (one mean and deviation per feature), at 30 Hz.
pub fn untrained_paper_tcn(
    features: &[String],
    normalization: Normalization,
    seed: u64,
) -> Result<TrainedModel> {
    if normalization.len() != features.len() {
        return Err(ModelError::Config(format!(
            "{} features but a normalisation of {}",
            features.len(),
            normalization.len()
        )));
    }
    let arch = Architecture::Tcn(TcnConfig::new(features.len()));
    let device = ComputeDevice::Flex.device();
    let network = arch.init(&device, &mut ModelRng::seed_from_u64(seed))?;
    let meta = ModelMeta {
        architecture: arch,
        features: features.to_vec(),
        classes: Class::ALL.to_vec(),
        rate_hz: 30.0,
        normalization,
        training: None,
    };
    TrainedModel::new(meta, network, device)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn latency_percentiles_are_nearest_rank() {
        // 1..=200 µs shuffled: p50 is the 100th value, p99 the 198th.
        let mut times: Vec<f64> = (1..=200).map(|i| ((i * 37) % 200 + 1) as f64).collect();
        let l = Latency::of_micros(&mut times).expect("200 times");
        assert_eq!(
            (l.n, l.p50_us, l.p99_us, l.max_us),
            (200, 100.0, 198.0, 200.0)
        );
        assert!((l.mean_us - 100.5).abs() < 1e-12);
        let one = Latency::of_micros(&mut [3.0]).expect("one time");
        assert_eq!((one.p50_us, one.p99_us, one.max_us), (3.0, 3.0, 3.0));
        assert_eq!(Latency::of_micros(&mut []), None);
    }

    #[test]
    fn side_by_side_takes_turns_and_counts_each_function_on_its_own() {
        let log = std::cell::RefCell::new(Vec::new());
        let mut a = |k: usize| log.borrow_mut().push(('a', k));
        let mut b = |k: usize| log.borrow_mut().push(('b', k));
        let l = side_by_side(1, 2, 2, &mut [&mut a as &mut dyn FnMut(usize), &mut b]);
        assert_eq!(l.len(), 2);
        assert!(l.iter().all(|l| l.n == 4));
        let want = [
            ('a', 0),
            ('b', 0),
            ('a', 1),
            ('a', 2),
            ('b', 1),
            ('b', 2),
            ('a', 3),
            ('a', 4),
            ('b', 3),
            ('b', 4),
        ];
        assert_eq!(*log.borrow(), want);
    }

    #[test]
    fn time_each_calls_every_index_once_in_order() {
        let mut seen = Vec::new();
        let l = time_each(3, 5, |k| seen.push(k));
        assert_eq!(seen, (0..8).collect::<Vec<_>>());
        assert_eq!(l.n, 5);
        assert!(l.mean_us >= 0.0 && l.p50_us <= l.max_us);
    }

    #[test]
    fn the_paper_tcn_has_the_papers_shape() {
        let features = vec!["a".to_string(), "b".to_string()];
        let norm = Normalization {
            mean: vec![0.0, 0.0],
            std: vec![20.0, 20.0],
        };
        let model = untrained_paper_tcn(&features, norm.clone(), 0).expect("a model");
        assert_eq!(model.meta.architecture.target_half(), 60);
        assert_eq!(model.meta.architecture.input_window(), 57);
        assert!(untrained_paper_tcn(&features[..1], norm, 0).is_err());
    }
}
