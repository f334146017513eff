use super::gait::STRIDE_LENGTH_M;
use super::protocol::STRIDES_PER_RAMP;
use super::sequence::SWITCH_DELAY_S;
use super::*;
use crate::schema::{Class, thigh_features};
use std::collections::BTreeSet;

fn cfg(users: usize, seed: u64) -> SynthConfig {
    SynthConfig {
        users,
        seed,
        rate_hz: 30.0,
    }
}

fn gen_truth(users: usize, seed: u64) -> Vec<Generated> {
    generate_with_truth(&cfg(users, seed)).expect("valid config")
}

/// Sample indices with time in [t0, t1).
fn span(seq: &Sequence, t0: f64, t1: f64) -> std::ops::Range<usize> {
    let a = (t0 * seq.rate_hz).ceil().max(0.0) as usize;
    let b = ((t1 * seq.rate_hz).ceil().max(0.0) as usize).min(seq.len());
    a.min(b)..b
}

fn percentile(values: &[f32], q: f64) -> f64 {
    let mut v: Vec<f32> = values.to_vec();
    v.sort_by(f32::total_cmp);
    let idx = ((v.len() - 1) as f64 * q).round() as usize;
    f64::from(v[idx])
}

/// Strides whose neighbours have the same activity: free of transition blending.
fn interior_strides(truth: &Truth, code: u16) -> Vec<usize> {
    let a = &truth.stride_activity;
    (1..a.len().saturating_sub(1))
        .filter(|&k| a[k] == code && a[k - 1] == code && a[k + 1] == code)
        .collect()
}

fn mean_stride_range(g: &Generated, code: u16, leg: usize) -> f64 {
    let ks = interior_strides(&g.truth, code);
    assert!(
        !ks.is_empty(),
        "{}: no interior strides of {code}",
        g.sequence.id
    );
    let col = &g.sequence.columns[leg];
    let ranges: Vec<f64> = ks
        .iter()
        .map(|&k| {
            let r = span(
                &g.sequence,
                g.truth.stride_starts_s[k],
                g.truth.stride_starts_s[k + 1],
            );
            percentile(&col[r.clone()], 0.95) - percentile(&col[r], 0.05)
        })
        .collect();
    ranges.iter().sum::<f64>() / ranges.len() as f64
}

fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let ma = a.iter().sum::<f64>() / n;
    let mb = b.iter().sum::<f64>() / n;
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    sab / (saa * sbb).sqrt()
}

fn moving_average(x: &[f64], half: usize) -> Vec<f64> {
    (0..x.len())
        .map(|i| {
            let a = i.saturating_sub(half);
            let b = (i + half + 1).min(x.len());
            x[a..b].iter().sum::<f64>() / (b - a) as f64
        })
        .collect()
}

#[test]
fn same_seed_same_output_different_seed_differs() {
    let a = generate(&cfg(2, 7)).expect("generate");
    let b = generate(&cfg(2, 7)).expect("generate");
    let c = generate(&cfg(2, 8)).expect("generate");
    assert_eq!(a, b);
    assert_ne!(a, c);
    // Not just a reorder: the signals themselves differ.
    let find = |v: &[Sequence], id: &str| {
        v.iter()
            .find(|s| s.id == id)
            .map(|s| s.columns[0].clone())
            .expect("sequence present")
    };
    assert_ne!(find(&a, "u01-r1-exo-off"), find(&c, "u01-r1-exo-off"));
}

#[test]
fn earlier_users_do_not_depend_on_the_user_count() {
    let two = generate(&cfg(2, 3)).expect("generate");
    let three = generate(&cfg(3, 3)).expect("generate");
    assert_eq!(two.len(), 12);
    assert_eq!(three.len(), 18);
    assert_eq!(two[..], three[..12]);
}

#[test]
fn rejects_bad_configs() {
    for bad in [
        SynthConfig {
            users: 0,
            ..SynthConfig::default()
        },
        SynthConfig {
            rate_hz: 0.0,
            ..SynthConfig::default()
        },
        SynthConfig {
            rate_hz: -30.0,
            ..SynthConfig::default()
        },
        SynthConfig {
            rate_hz: f64::NAN,
            ..SynthConfig::default()
        },
        SynthConfig {
            rate_hz: f64::INFINITY,
            ..SynthConfig::default()
        },
        SynthConfig {
            rate_hz: 30_000.0,
            ..SynthConfig::default()
        },
    ] {
        assert!(generate(&bad).is_err(), "{bad:?} accepted");
    }
    assert_eq!(SynthConfig::default().rate_hz, 30.0);
    assert!(SynthConfig::default().validate().is_ok());
}

#[test]
fn six_sequences_per_user_with_ids_and_conditions() {
    let seqs = generate(&cfg(3, 11)).expect("generate");
    assert_eq!(seqs.len(), 18);
    let mut orders = BTreeSet::new();
    for (u, chunk) in seqs.chunks(6).enumerate() {
        let user = format!("u{:02}", u + 1);
        let ids: BTreeSet<String> = chunk.iter().map(|s| s.id.clone()).collect();
        let expected: BTreeSet<String> = (1..=3)
            .flat_map(|r| ["on", "off"].map(|c| format!("{user}-r{r}-exo-{c}")))
            .collect();
        assert_eq!(ids, expected);
        for s in chunk {
            assert_eq!(s.user.as_str(), user);
            assert!(s.id.ends_with(&s.condition), "{} vs {}", s.id, s.condition);
            assert!(s.condition == "exo-on" || s.condition == "exo-off");
        }
        orders.insert(
            chunk
                .iter()
                .map(|s| s.id[4..].to_string())
                .collect::<Vec<_>>(),
        );
    }
    // The walking order is randomised per user.
    assert!(orders.len() > 1, "all users walked in the same order");
}

#[test]
fn shapes_and_features() {
    let names: Vec<String> = thigh_features().into_iter().map(|f| f.name).collect();
    assert_eq!(names.len(), 4);
    for s in generate(&cfg(1, 1)).expect("generate") {
        s.check_shape().expect("shape");
        assert_eq!(s.feature_names, names);
        assert_eq!(s.rate_hz, 30.0);
        assert!(s.columns.iter().flatten().all(|v| v.is_finite()));
        let known: BTreeSet<u16> = ROUTE_CODES.iter().map(|c| c.0).collect();
        assert!(s.activity.iter().all(|a| known.contains(a)));
    }
    assert_eq!(activity_names().len(), 5);
}

#[test]
fn rate_sets_sample_count() {
    let at = |rate_hz| {
        generate(&SynthConfig {
            users: 1,
            seed: 5,
            rate_hz,
        })
        .expect("generate")
    };
    let (a, b) = (at(30.0), at(100.0));
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.id, y.id);
        // Same seed, same plan: the durations agree within a sample or two.
        assert!((x.duration_s() - y.duration_s()).abs() < 0.1, "{}", x.id);
        assert_eq!(y.rate_hz, 100.0);
    }
}

#[test]
fn every_sequence_has_all_classes_and_excluded_only_at_the_ends() {
    for g in gen_truth(2, 21) {
        let s = &g.sequence;
        let (counts, excluded) = s.class_counts();
        assert!(counts.iter().all(|&c| c > 0), "{}: {counts:?}", s.id);
        assert!(excluded > 0);
        let head = s
            .labels
            .iter()
            .take_while(|l| **l == Label::Excluded)
            .count();
        let tail = s
            .labels
            .iter()
            .rev()
            .take_while(|l| **l == Label::Excluded)
            .count();
        assert_eq!(head + tail, excluded, "{}: Excluded inside the walk", s.id);
        for (secs, what) in [(head, "start"), (tail, "end")] {
            let secs = secs as f64 / s.rate_hz;
            assert!((2.9..=5.2).contains(&secs), "{} {what}: {secs} s", s.id);
        }
        for (l, a) in s.labels.iter().zip(&s.activity) {
            assert_eq!(*l == Label::Excluded, *a == ACT_STANDING, "{}", s.id);
        }
    }
}

#[test]
fn routes_follow_the_protocol() {
    for g in gen_truth(2, 4) {
        let count = |code| {
            g.truth
                .stride_activity
                .iter()
                .filter(|&&a| a == code)
                .count()
        };
        // Every route climbs and descends ten ramps in all (route 3: 2 + 8 of each).
        assert_eq!(
            count(ACT_STAIR_ASCENT),
            10 * STRIDES_PER_RAMP,
            "{}",
            g.sequence.id
        );
        assert_eq!(count(ACT_STAIR_DESCENT), 10 * STRIDES_PER_RAMP);
        let metres = match g.truth.route {
            1 | 3 => 140.0,
            _ => 40.0,
        };
        let level = count(ACT_LEVEL) as f64;
        let nominal = metres / STRIDE_LENGTH_M;
        assert!(
            (level - nominal).abs() <= nominal * 0.06 + 1.0,
            "{}: {level} level strides",
            g.sequence.id
        );
        // Ramps are separated by landings: count the ramp runs in the sample activity.
        let runs = |code| {
            let a = &g.sequence.activity;
            (0..a.len())
                .filter(|&i| a[i] == code && (i == 0 || a[i - 1] != code))
                .count()
        };
        assert_eq!(runs(ACT_STAIR_ASCENT), 10);
        assert_eq!(runs(ACT_STAIR_DESCENT), 10);
        let landings = runs(ACT_LANDING);
        // Between the ramps of each staircase, plus the turn between route 3's two short
        // staircases: 7 + 1 + 1 + 1 + 7; routes 1 and 2: 9 + 9.
        let expected = if g.truth.route == 3 { 17 } else { 18 };
        assert_eq!(landings, expected, "{}", g.sequence.id);
        // Minutes of data, not seconds or hours.
        let d = g.sequence.duration_s();
        assert!((100.0..400.0).contains(&d), "{}: {d} s", g.sequence.id);
    }
}

#[test]
fn stride_range_orders_sa_over_lg_over_sd() {
    for g in gen_truth(3, 9) {
        for leg in 0..2 {
            let sa = mean_stride_range(&g, ACT_STAIR_ASCENT, leg);
            let lg = mean_stride_range(&g, ACT_LEVEL, leg);
            let sd = mean_stride_range(&g, ACT_STAIR_DESCENT, leg);
            assert!(
                sa > lg * 1.15 && lg > sd * 1.15,
                "{}: {sa} {lg} {sd}",
                g.sequence.id
            );
            // And near the designed ranges, allowing for the user's ±15 % and the exosuit.
            assert!((42.0..75.0).contains(&sa), "{}: SA {sa}", g.sequence.id);
            assert!((30.0..52.0).contains(&lg), "{}: LG {lg}", g.sequence.id);
            assert!((20.0..40.0).contains(&sd), "{}: SD {sd}", g.sequence.id);
        }
    }
}

/// Strides per second from hysteresis zero crossings of the mean-removed angle over the
/// interior strides of `code` (each maximal run of them taken separately).
fn crossing_cadence(g: &Generated, code: u16) -> f64 {
    let ks = interior_strides(&g.truth, code);
    let mut runs: Vec<(usize, usize)> = Vec::new();
    for k in ks {
        match runs.last_mut() {
            Some(r) if r.1 == k => r.1 = k + 1,
            _ => runs.push((k, k + 1)),
        }
    }
    let (mut crossings, mut seconds) = (0usize, 0.0);
    for (k0, k1) in runs {
        let t0 = g.truth.stride_starts_s[k0];
        let t1 = g.truth.stride_starts_s[k1];
        let r = span(&g.sequence, t0, t1);
        let x: Vec<f64> = g.sequence.columns[0][r]
            .iter()
            .map(|&v| f64::from(v))
            .collect();
        let mean = x.iter().sum::<f64>() / x.len() as f64;
        let mut state = 0i8;
        for v in x {
            let s = if v - mean > 3.0 {
                1
            } else if v - mean < -3.0 {
                -1
            } else {
                0
            };
            if s != 0 && s != state {
                if state != 0 {
                    crossings += 1;
                }
                state = s;
            }
        }
        seconds += t1 - t0;
    }
    crossings as f64 / 2.0 / seconds
}

#[test]
fn cadence_differs_between_sa_and_lg() {
    for g in gen_truth(2, 13) {
        let sa = crossing_cadence(&g, ACT_STAIR_ASCENT);
        let lg = crossing_cadence(&g, ACT_LEVEL);
        assert!(lg > sa * 1.12, "{}: LG {lg} SA {sa}", g.sequence.id);
        assert!((0.65..1.2).contains(&lg), "{}: LG {lg}", g.sequence.id);
    }
}

#[test]
fn velocity_is_the_derivative_of_the_angle() {
    for g in gen_truth(1, 17) {
        let s = &g.sequence;
        for leg in 0..2 {
            let angle: Vec<f64> = s.columns[leg].iter().map(|&v| f64::from(v)).collect();
            let vel: Vec<f64> = s.columns[2 + leg].iter().map(|&v| f64::from(v)).collect();
            let angle = moving_average(&angle, 2);
            let vel = moving_average(&vel, 2);
            let n = angle.len();
            let diff: Vec<f64> = (1..n - 1)
                .map(|i| (angle[i + 1] - angle[i - 1]) * s.rate_hz / 2.0)
                .collect();
            let v = &vel[1..n - 1];
            let r = correlation(&diff, v);
            assert!(r > 0.9, "{} leg {leg}: r = {r}", s.id);
            // Same scale, not merely proportional: least-squares slope near 1.
            let slope = diff.iter().zip(v).map(|(a, b)| a * b).sum::<f64>()
                / v.iter().map(|b| b * b).sum::<f64>();
            assert!(
                (0.85..1.1).contains(&slope),
                "{} leg {leg}: slope {slope}",
                s.id
            );
        }
    }
}

#[test]
fn label_switch_lags_the_true_transition() {
    let mut entered_sa_from_walking = 0;
    for g in gen_truth(2, 23) {
        let s = &g.sequence;
        let dt = 1.0 / s.rate_hz;
        for tr in &g.truth.transitions {
            let first = s
                .labels
                .iter()
                .enumerate()
                .position(|(i, l)| *l == tr.to && i as f64 * dt >= tr.time_s - 1.0)
                .expect("new label appears") as f64
                * dt;
            if tr.from == Label::Excluded || tr.to == Label::Excluded {
                assert!((first - tr.time_s).abs() <= dt + 1e-9, "{}: {tr:?}", s.id);
            } else {
                let lag = first - tr.time_s;
                assert!(
                    (SWITCH_DELAY_S.0 - 1e-9..=SWITCH_DELAY_S.1 + dt).contains(&lag),
                    "{}: lag {lag} for {tr:?}",
                    s.id
                );
            }
        }
        // Entering a staircase from walking, the first SA label comes after the first
        // ascent stride starts: that stride's first samples are already stair kinematics
        // under the previous label. (Route 1 starts on the stairs, where the label begins
        // with the walk; that case is the exact trim checked above.)
        for tr in g
            .truth
            .transitions
            .iter()
            .filter(|tr| tr.to == Label::Class(Class::SA) && tr.from != Label::Excluded)
        {
            entered_sa_from_walking += 1;
            let i = (tr.time_s * s.rate_hz).ceil() as usize;
            assert_eq!(s.activity[i], ACT_STAIR_ASCENT, "{}", s.id);
            assert_eq!(s.labels[i], tr.from, "{}", s.id);
            let first_sa = (i..s.len())
                .find(|&j| s.labels[j] == Label::Class(Class::SA))
                .expect("SA label") as f64
                * dt;
            assert!(first_sa >= tr.time_s + SWITCH_DELAY_S.0 - 1e-9, "{}", s.id);
        }
    }
    // Routes 2 and 3 enter the stairs upwards from level ground.
    assert!(entered_sa_from_walking >= 6, "{entered_sa_from_walking}");
}

#[test]
fn legs_are_anti_phase_on_level_ground() {
    for g in gen_truth(2, 29) {
        let s = &g.sequence;
        // The first level section only (route 3 has two, with stairs between).
        let ks = interior_strides(&g.truth, ACT_LEVEL);
        let k0 = ks[0];
        let k1 = ks
            .windows(2)
            .find(|w| w[1] != w[0] + 1)
            .map_or(ks[ks.len() - 1], |w| w[0])
            + 1;
        let r = span(s, g.truth.stride_starts_s[k0], g.truth.stride_starts_s[k1]);
        let left: Vec<f64> = s.columns[0][r.clone()]
            .iter()
            .map(|&v| f64::from(v))
            .collect();
        let right: Vec<f64> = s.columns[1][r].iter().map(|&v| f64::from(v)).collect();
        let c = correlation(&left, &right);
        assert!(c < -0.7, "{}: correlation {c}", s.id);
    }
}

#[test]
fn exosuit_enlarges_the_stride_range() {
    let gens = gen_truth(3, 31);
    for u in 0..3 {
        let user = format!("u{:02}", u + 1);
        let range = |exo: &str| {
            let g = gens
                .iter()
                .find(|g| g.sequence.id == format!("{user}-r1-exo-{exo}"))
                .expect("sequence");
            (mean_stride_range(g, ACT_LEVEL, 0) + mean_stride_range(g, ACT_LEVEL, 1)) / 2.0
        };
        let ratio = range("on") / range("off");
        assert!((1.015..1.08).contains(&ratio), "{user}: ratio {ratio}");
    }
}

#[test]
fn standing_shows_only_sensor_noise() {
    for g in gen_truth(1, 37) {
        let s = &g.sequence;
        // Over the first standing second the leg is still: sample-to-sample changes are
        // the white noise (σ√2) and a negligible drift.
        let n = s.rate_hz as usize;
        let col = &s.columns[0][..n];
        let d: Vec<f64> = col.windows(2).map(|w| f64::from(w[1] - w[0])).collect();
        let sd = (d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64).sqrt() / 2f64.sqrt();
        assert!((0.3..0.75).contains(&sd), "{}: angle noise {sd}", s.id);
        let v = &s.columns[2][..n];
        let vsd = (v.iter().map(|x| f64::from(*x).powi(2)).sum::<f64>() / n as f64).sqrt();
        assert!((3.0..7.5).contains(&vsd), "{}: velocity noise {vsd}", s.id);
    }
}
