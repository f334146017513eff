use super::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::{PI, TAU};

pub(crate) const RATE: f64 = 30.0;

/// A sinusoidal thigh: `mean + amp·sin(2π·t/period + phase0)`, with its exact velocity.
pub(crate) fn sine_gait(
    n: usize,
    period_s: f64,
    amp: f64,
    mean: f64,
    phase0: f64,
) -> (Vec<f64>, Vec<f64>) {
    let w = TAU / period_s;
    (0..n)
        .map(|i| {
            let t = i as f64 / RATE;
            (
                mean + amp * (w * t + phase0).sin(),
                amp * w * (w * t + phase0).cos(),
            )
        })
        .unzip()
}

/// Sample times (in samples, fractional) of the maxima (`max == true`) or minima of the
/// sine in `0..n`.
fn true_extremes(n: usize, period_s: f64, phase0: f64, max: bool) -> Vec<f64> {
    let target = if max { PI / 2.0 } else { 3.0 * PI / 2.0 };
    let period = period_s * RATE;
    let mut out = Vec::new();
    let mut m = -2.0;
    loop {
        let s = ((target - phase0) / TAU + m) * period;
        if s > n as f64 {
            break;
        }
        if s >= 0.0 {
            out.push(s);
        }
        m += 1.0;
    }
    out
}

fn run(est: &mut PhaseEstimator, angle: &[f64], velocity: Option<&[f64]>) -> Vec<(u64, GaitEvent)> {
    let mut events = Vec::new();
    for (i, &a) in angle.iter().enumerate() {
        let v = velocity.map(|v| v[i]);
        if let Some(e) = est.push(a, v).expect("finite sample") {
            events.push((i as u64, e));
        }
    }
    events
}

fn t1s(events: &[(u64, GaitEvent)]) -> Vec<u64> {
    events
        .iter()
        .filter_map(|(_, e)| match e {
            GaitEvent::T1 { sample } => Some(*sample),
            _ => None,
        })
        .collect()
}

fn t2s(events: &[(u64, GaitEvent)]) -> Vec<(u64, u64)> {
    events
        .iter()
        .filter_map(|(_, e)| match e {
            GaitEvent::T2 { t2, t3, .. } => Some((*t2, *t3)),
            _ => None,
        })
        .collect()
}

fn assert_alternate(events: &[(u64, GaitEvent)]) {
    for pair in events.windows(2) {
        let same = matches!(
            (pair[0].1, pair[1].1),
            (GaitEvent::T1 { .. }, GaitEvent::T1 { .. })
                | (GaitEvent::T2 { .. }, GaitEvent::T2 { .. })
        );
        assert!(!same, "events do not alternate: {pair:?}");
    }
}

/// Every true extreme between the first second and the last five samples is matched by an
/// event within `tol` samples, and every event after the first second lies within `tol` of
/// a true extreme.
fn assert_matches(found: &[u64], truth: &[f64], n: usize, tol: f64, what: &str) {
    let near = |f: f64, set: &[f64]| set.iter().any(|t| (f - t).abs() <= tol);
    let found_f: Vec<f64> = found.iter().map(|&f| f as f64).collect();
    let inner: Vec<f64> = truth
        .iter()
        .copied()
        .filter(|&t| t > RATE && t < n as f64 - 5.0)
        .collect();
    assert!(inner.len() >= 10, "{what}: too few extremes {inner:?}");
    for &t in &inner {
        assert!(
            near(t, &found_f),
            "{what}: no event near the extreme at {t:.2}; events {found:?}"
        );
    }
    for &f in found.iter().filter(|&&f| f as f64 > RATE + tol) {
        assert!(
            near(f as f64, truth),
            "{what}: event at {f} is not near an extreme; extremes {truth:?}"
        );
    }
}

/// The events alternate, T1 at every maximum of the sine gait and T2 at every minimum,
/// within a sample.
fn assert_at_the_extremes(events: &[(u64, GaitEvent)], n: usize, period: f64, phase0: f64) {
    assert_alternate(events);
    assert_matches(
        &t1s(events),
        &true_extremes(n, period, phase0, true),
        n,
        1.0,
        "T1",
    );
    let t2: Vec<u64> = t2s(events).iter().map(|p| p.0).collect();
    assert_matches(&t2, &true_extremes(n, period, phase0, false), n, 1.0, "T2");
}

#[test]
fn phase_events_at_the_sine_extremes_and_alternating() {
    let (n, period, phase0) = (600, 1.1, 0.3);
    let (angle, velocity) = sine_gait(n, period, 20.0, 8.0, phase0);
    let mut est = PhaseEstimator::new(PhaseConfig::default(), RATE).expect("valid");
    let events = run(&mut est, &angle, Some(&velocity));
    assert_at_the_extremes(&events, n, period, phase0);
    // Detected soon after the event.
    for (at, e) in &events {
        let s = match e {
            GaitEvent::T1 { sample } => *sample,
            GaitEvent::T2 { t2, .. } => *t2,
        };
        assert!(*at >= s && *at - s <= 3, "detected at {at}, event at {s}");
    }
    // The stride estimate converges on the period.
    assert!((est.stride_samples() - period * RATE).abs() <= 1.0);
}

#[test]
fn phase_t3_is_t2_plus_forty_percent_of_the_stride() {
    let (n, period) = (900, 1.3);
    let (angle, velocity) = sine_gait(n, period, 25.0, 10.0, 0.0);
    let mut est = PhaseEstimator::new(PhaseConfig::default(), RATE).expect("valid");
    let events = run(&mut est, &angle, Some(&velocity));
    let swings = t2s(&events);
    assert!(swings.len() >= 15, "{swings:?}");
    // Before two heel strikes the default stride (1.1 s) is used: 0.4 · 33 = 13.2 samples.
    let (t2, t3) = swings[0];
    assert_eq!(t3 - t2, 13, "default stride");
    // Once strides are known, T3 − T2 = 0.4 · 39 samples = 15.6 within a sample.
    for &(t2, t3) in &swings[3..] {
        let expected = 0.4 * period * RATE;
        assert!(
            ((t3 - t2) as f64 - expected).abs() <= 1.0,
            "T3 − T2 = {} against {expected}",
            t3 - t2
        );
    }
}

#[test]
fn phase_is_robust_to_noise_and_wiggles() {
    let (n, period, phase0) = (900, 1.0, 1.0);
    let (mut angle, mut velocity) = sine_gait(n, period, 20.0, 5.0, phase0);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for i in 0..n {
        angle[i] += rng.random_range(-0.8..0.8);
        velocity[i] += rng.random_range(-15.0..15.0);
    }
    let mut est = PhaseEstimator::new(PhaseConfig::default(), RATE).expect("valid");
    let events = run(&mut est, &angle, Some(&velocity));
    assert_alternate(&events);
    // Noise flattens the peaks: within two samples.
    let truth = true_extremes(n, period, phase0, true);
    assert_matches(&t1s(&events), &truth, n, 2.0, "noisy T1");
    let t2: Vec<u64> = t2s(&events).iter().map(|p| p.0).collect();
    let truth = true_extremes(n, period, phase0, false);
    assert_matches(&t2, &truth, n, 2.0, "noisy T2");
    // Standing with sensor noise: no events at all, and the phase becomes unknown.
    let mut still = PhaseEstimator::new(PhaseConfig::default(), RATE).expect("valid");
    for _ in 0..300 {
        let a = 3.0 + rng.random_range(-1.0..1.0);
        let v = rng.random_range(-20.0..20.0);
        assert_eq!(still.push(a, Some(v)).expect("finite"), None);
    }
    assert_eq!(still.phase().phase, GaitPhase::Unknown);
}

#[test]
fn phase_velocity_derived_from_the_angle_when_absent() {
    let (n, period, phase0) = (600, 1.2, 2.0);
    let (angle, _) = sine_gait(n, period, 20.0, 0.0, phase0);
    let mut est = PhaseEstimator::new(PhaseConfig::default(), RATE).expect("valid");
    let events = run(&mut est, &angle, None);
    assert_at_the_extremes(&events, n, period, phase0);
}

#[test]
fn phase_progress_and_state_follow_the_events() {
    let (angle, velocity) = sine_gait(400, 1.0, 20.0, 0.0, 0.0);
    let mut est = PhaseEstimator::new(PhaseConfig::default(), RATE).expect("valid");
    assert_eq!(est.phase(), LegPhase::UNKNOWN);
    let mut seen = [false; 2];
    let mut last_progress = None::<f64>;
    for (i, (&a, &v)) in angle.iter().zip(&velocity).enumerate() {
        let event = est.push(a, Some(v)).expect("finite");
        let p = est.phase();
        match p.phase {
            GaitPhase::Stance => {
                seen[0] = true;
                let x = p.progress.expect("known");
                assert!((0.0..=0.6).contains(&x), "stance progress {x}");
                assert!(p.t1.is_some() && p.t2.is_none());
            }
            GaitPhase::Swing => {
                seen[1] = true;
                let x = p.progress.expect("known");
                assert!((0.6..1.0).contains(&x), "swing progress {x}");
                assert!(p.t2.is_some() && p.t3 > p.t2);
            }
            GaitPhase::Unknown => assert!(i < 40, "unknown at {i}"),
        }
        // Progress only grows within a cycle; it restarts at a T1.
        if let (Some(prev), Some(x)) = (last_progress, p.progress)
            && !matches!(event, Some(GaitEvent::T1 { .. }))
        {
            assert!(x >= prev - 1e-12, "progress went back at {i}: {prev} → {x}");
        }
        last_progress = p.progress;
    }
    assert!(seen[0] && seen[1]);
}

#[test]
fn phase_config_checks_and_rejects_non_finite_samples() {
    assert!(PhaseConfig::default().check().is_ok());
    let bad = [
        PhaseConfig {
            swing_fraction: 1.0,
            ..Default::default()
        },
        PhaseConfig {
            min_stride_s: 2.0,
            ..Default::default()
        },
        PhaseConfig {
            refractory_s: f64::NAN,
            ..Default::default()
        },
        PhaseConfig {
            derive_span: 0,
            ..Default::default()
        },
    ];
    for c in bad {
        assert!(c.check().is_err(), "{c:?}");
    }
    assert!(PhaseEstimator::new(PhaseConfig::default(), 0.0).is_err());
    let mut est = PhaseEstimator::new(PhaseConfig::default(), RATE).expect("valid");
    assert!(est.push(f64::NAN, None).is_err());
    assert!(est.push(1.0, Some(f64::INFINITY)).is_err());
    assert_eq!(est.samples_seen(), 0);
}

/// The raw HuGaDB folder beside the checkout (`../shared/datasets/hugadb-v1`;
/// `GAITCAST_HUGADB` overrides it). The recordings are part of the checkout's surroundings
/// here and in CI, so a missing folder fails the test, naming the path, rather than letting
/// it pass without checking anything.
fn hugadb_dir() -> std::path::PathBuf {
    let dir = match std::env::var_os("GAITCAST_HUGADB") {
        Some(p) => std::path::PathBuf::from(p),
        // The checkout at run time, not only at compile time: a shared build cache may hold
        // a test binary built in another clone.
        None => std::path::PathBuf::from(
            std::env::var_os("CARGO_MANIFEST_DIR")
                .unwrap_or_else(|| env!("CARGO_MANIFEST_DIR").into()),
        )
        .join("../../../shared/datasets/hugadb-v1"),
    };
    assert!(
        dir.join("files.tsv").is_file(),
        "HuGaDB v1 is missing at {} (../shared/datasets/hugadb-v1 beside the workspace, or \
         set GAITCAST_HUGADB): this test needs the real recordings",
        dir.display()
    );
    dir
}

/// On real recordings: during level walking (runs of LG labels of at least 6 s, their first
/// and last second dropped), each leg's heel strikes come at a human cadence.
#[test]
fn phase_cadence_on_real_hugadb_walking() {
    use gaitcast_data::hugadb::{ImportOptions, convert, parse_file};
    use gaitcast_data::{Class, Label};
    let dir = hugadb_dir();
    let files = [
        "HuGaDB_v1_various_01_04.txt",
        "HuGaDB_v1_various_01_05.txt",
        "HuGaDB_v1_various_04_04.txt",
        "HuGaDB_v1_various_06_05.txt",
        "HuGaDB_v1_various_07_05.txt",
    ];
    let mut checked = 0;
    for file in files {
        let raw = parse_file(&dir.join(file)).expect("a real file parses");
        let Some(seq) = convert(&raw, &ImportOptions::default())
            .expect("converts")
            .sequence
        else {
            continue;
        };
        let rate = seq.rate_hz;
        // LG runs of at least 6 s.
        let mut runs = Vec::new();
        let mut start = None;
        for (i, l) in seq.labels.iter().chain([&Label::Excluded]).enumerate() {
            match (start, *l == Label::Class(Class::LG)) {
                (None, true) => start = Some(i),
                (Some(s), false) => {
                    if (i - s) as f64 >= 6.0 * rate {
                        runs.push((s + rate as usize, i - rate as usize));
                    }
                    start = None;
                }
                _ => {}
            }
        }
        for side in ["left", "right"] {
            let angle = seq.feature(&format!("{side}_thigh_angle")).expect("angle");
            let velocity = seq.feature(&format!("{side}_thigh_velocity"));
            for derived in [false, true] {
                let mut est = PhaseEstimator::new(PhaseConfig::default(), rate).expect("ok");
                let mut t1 = Vec::new();
                for (i, &a) in angle.iter().enumerate() {
                    let v = velocity.filter(|_| !derived).map(|v| f64::from(v[i]));
                    if let Some(GaitEvent::T1 { sample }) =
                        est.push(f64::from(a), v).expect("finite")
                    {
                        t1.push(sample as usize);
                    }
                }
                for &(a, b) in &runs {
                    let n = t1.iter().filter(|&&s| s >= a && s < b).count();
                    let cadence = n as f64 / ((b - a) as f64 / rate);
                    println!(
                        "{} {side} derived={derived} {:.1}-{:.1} s: {n} strides, {cadence:.2}/s",
                        seq.id,
                        a as f64 / rate,
                        b as f64 / rate
                    );
                    assert!(
                        (0.6..=1.6).contains(&cadence),
                        "{} {side} (derived velocity: {derived}), {:.1}-{:.1} s: {cadence:.2} \
                         strides/s",
                        seq.id,
                        a as f64 / rate,
                        b as f64 / rate
                    );
                    checked += 1;
                }
            }
        }
    }
    assert!(checked >= 8, "only {checked} walking runs checked");
}
