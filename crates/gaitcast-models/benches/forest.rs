//! The random forest on a HuGaDB-sized problem: fitting (100 trees, the default parameters)
//! and predicting, per row, measured in the same run.
//!
//! ```text
//! cargo bench --workspace --bench forest               # the bench profile (release)
//! cargo bench --workspace --bench forest --profile dev # the profile `gaitcast run` fits in
//! GAITCAST_BENCH_FOREST_ROWS=200000 cargo bench --workspace --bench forest   # the old size
//! ```
//!
//! Rows have 24 features (8 window statistics × 3 signals, as the paper's forest), three
//! classes, one feature in three carrying the class. Criterion times a fit on
//! `GAITCAST_BENCH_FOREST_ROWS` rows (default 20,000) and a prediction of 20,000 rows; the
//! `RATIO` line gives both per row and predict / fit. Nothing here is asserted.

use std::time::{Duration, Instant};

use criterion::{Criterion, SamplingMode, Throughput};
use gaitcast_models::forest::ForestParams;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const FEATURES: usize = 24;
const PREDICT_ROWS: usize = 20_000;

fn rows() -> usize {
    std::env::var("GAITCAST_BENCH_FOREST_ROWS")
        .ok()
        .and_then(|v| v.parse().ok())
        .filter(|n| *n >= PREDICT_ROWS)
        .unwrap_or(PREDICT_ROWS)
}

fn problem(n: usize) -> (Vec<f32>, Vec<usize>) {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut x = Vec::with_capacity(n * FEATURES);
    let mut y = Vec::with_capacity(n);
    for _ in 0..n {
        let c = rng.random_range(0..3usize);
        for j in 0..FEATURES {
            let signal = if j % 3 == 0 { c as f32 * 0.3 } else { 0.0 };
            x.push(signal + rng.random_range(-1.0f32..1.0));
        }
        y.push(c);
    }
    (x, y)
}

fn main() {
    let n = rows();
    let (x, y) = problem(n);
    let params = ForestParams::default().check().expect("valid parameters");
    let fit = || params.fit(&x, FEATURES, &y).expect("fits");
    let forest = fit();
    let rows = &x[..PREDICT_ROWS * FEATURES];
    let mut c = Criterion::default()
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(5))
        .configure_from_args();
    {
        let mut group = c.benchmark_group("forest");
        group.sampling_mode(SamplingMode::Flat).sample_size(10);
        group.throughput(Throughput::Elements(n as u64));
        group.bench_function(format!("fit_{n}_rows"), |b| {
            b.iter(|| std::hint::black_box(fit().trees().len()))
        });
        group.throughput(Throughput::Elements(PREDICT_ROWS as u64));
        group.bench_function(format!("predict_{PREDICT_ROWS}_rows"), |b| {
            b.iter(|| std::hint::black_box(forest.predict_proba(rows).expect("predicts").len()))
        });
        group.finish();
    }
    c.final_summary();
    let median = |f: &dyn Fn()| {
        let mut v: Vec<f64> = (0..3)
            .map(|_| {
                let t = Instant::now();
                f();
                t.elapsed().as_secs_f64()
            })
            .collect();
        v.sort_by(f64::total_cmp);
        v[1]
    };
    let fit_s = median(&|| {
        std::hint::black_box(fit().trees().len());
    });
    let predict_s = median(&|| {
        std::hint::black_box(forest.predict_proba(rows).expect("predicts").len());
    });
    let (fit_us, predict_us) = (
        fit_s * 1e6 / n as f64,
        predict_s * 1e6 / PREDICT_ROWS as f64,
    );
    println!(
        "RATIO forest (100 trees, {FEATURES} features): fit {fit_s:.2} s for {n} rows \
         ({fit_us:.2} µs per row), predict {:.1} ms for {PREDICT_ROWS} rows ({predict_us:.3} µs \
         per row), {} nodes in the first tree; predict / fit per row = {:.3}",
        predict_s * 1e3,
        forest.trees()[0].n_nodes(),
        predict_us / fit_us
    );
}
