//! Renders a sample experiment page from made-up, paper-like numbers (3 models, 5 users, the
//! whole target window, one sequence, the suit pipeline per user, three self-labelling days,
//! training logs) and writes it to `/tmp/gaitcast-sample/index.html` (or the folder given as the
//! first argument), with an index page over it in `overview/index.html` beside it.
//!
//! ```text
//! cargo run -p gaitcast-report --example sample_report [-- DIR]
//! ```
//!
//! The data is synthetic and the page says so; it exists to look at the layout.

use std::f64::consts::PI;
use std::path::PathBuf;

use gaitcast_report::{
    ConfusionCell, CurveKind, CurvePoint, DayRun, DeclaredComparison, ExperimentData, IndexEntry,
    RunInfo, Signal, SuitLagRow, SuitTransitionRow, SuitUserRow, Timeline, TrainPoint, UserScore,
    WindowProbs, render_experiment, render_index, write_report,
};

/// A tiny deterministic generator (SplitMix64), so the page is the same on every run.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Roughly normal noise (sum of uniforms).
    fn noise(&mut self, sd: f64) -> f64 {
        let s: f64 = (0..4).map(|_| self.next()).sum::<f64>() - 2.0;
        s * sd * 1.7
    }
}

const SPEC: &str = "\
# Paper Sec. V-B: estimation over the whole target window -N..+N.
name: sample-target-window
description: >-
  Estimation in a time window: AUROC per target-window offset for TCN, Transformer and the
  RF repeat baseline, leave-one-user-out (sample data).
dataset:
  path: data/synthetic-v1
  features: [left_thigh_angle, right_thigh_angle]
window:
  target-half: 60
  edge: full-window
folds: leave-one-user-out
seeds: [0, 1, 2]
models:
  tcn: {arch: tcn, channels: [16, 32, 64], kernel: 5, dilations: [1, 2, 4], lr: 1.0e-3, epochs: 30}
  transformer: {arch: transformer, d-model: 32, heads: 4, input-window: 57, lr: 1.0e-3, epochs: 30}
  rf: {arch: random-forest, trees: 100, window: 60, min-samples-leaf: 5}
protocol: cross-validation
";

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args()
        .nth(1)
        .map_or_else(|| PathBuf::from("/tmp/gaitcast-sample"), PathBuf::from);
    let data = sample();
    let page = write_report(&dir, &render_experiment(&data)?)?;
    let index = render_index(&[IndexEntry {
        name: data.name.clone(),
        href: "../index.html".to_owned(),
        description: data.description.clone(),
        dataset: data.dataset.clone(),
        code_version: data.code_version.clone(),
        synthetic: true,
        models: vec!["tcn".into(), "transformer".into(), "rf".into()],
        n_runs: data.runs.len(),
        n_failed: data.runs.iter().filter(|r| r.status != "done").count(),
        headline: Some("tcn 0.962 · transformer 0.955 · rf 0.925 mean AUROC at k".to_owned()),
        generated_at: data.generated_at.clone(),
    }])?;
    let overview = write_report(dir.join("overview"), &index)?;
    println!("{}", page.display());
    println!("{}", overview.display());
    Ok(())
}

pub fn sample() -> ExperimentData {
    let mut rng = Rng(7);
    let models = ["tcn", "transformer", "rf"];
    let users = ["01", "02", "03", "04", "05"];
    let rate_hz = 30.0;

    let mut runs = Vec::new();
    let mut train_curves = Vec::new();
    for (mi, model) in models.iter().enumerate() {
        for (fold, user) in users.iter().enumerate() {
            for seed in 0..3u64 {
                let run_id = format!(
                    "{:08x}{:04x}",
                    0x5a17_0000u32 + (mi as u32) * 256 + fold as u32 * 16 + seed as u32,
                    fold * 7 + 3
                );
                let failed = *model == "transformer" && fold == 3 && seed == 2;
                runs.push(RunInfo {
                    run_id: run_id.clone(),
                    model: (*model).to_owned(),
                    arch: if *model == "rf" {
                        "random-forest".to_owned()
                    } else {
                        (*model).to_owned()
                    },
                    fold: Some(fold.to_string()),
                    user: Some((*user).to_owned()),
                    seed: Some(seed),
                    arm: None,
                    day: None,
                    status: if failed { "failed" } else { "done" }.to_owned(),
                    error: failed.then(|| "training diverged: loss is NaN at epoch 12".to_owned()),
                    wall_s: Some(match *model {
                        "tcn" => 180.0 + rng.next() * 40.0,
                        "transformer" => 420.0 + rng.next() * 90.0,
                        _ => 35.0 + rng.next() * 10.0,
                    }),
                    cpu_s: Some(match *model {
                        "tcn" => 340.0 + rng.next() * 60.0,
                        "transformer" => 800.0 + rng.next() * 120.0,
                        _ => 60.0 + rng.next() * 15.0,
                    }),
                    peak_rss_mb: Some(380.0 + rng.next() * 90.0),
                    shared_runs: Some(u32::from(seed > 0)),
                    host: Some("lab-node-1".to_owned()),
                });
                if *model != "rf" && !failed {
                    let (start, floor, speed) = if *model == "tcn" {
                        (1.05, 0.12, 0.16)
                    } else {
                        (1.1, 0.15, 0.11)
                    };
                    for epoch in 1..=30u32 {
                        let e = f64::from(epoch);
                        let train = floor + (start - floor) * (-speed * e).exp() + rng.noise(0.01);
                        let val = floor
                            + 0.07
                            + (start - floor) * (-speed * 0.8 * e).exp()
                            + 0.0015 * e
                            + rng.noise(0.015);
                        train_curves.push(TrainPoint {
                            model: (*model).to_owned(),
                            run_id: run_id.clone(),
                            epoch,
                            train_loss: train,
                            val_loss: Some(val),
                        });
                    }
                }
            }
        }
    }

    let per_user = [
        ("tcn", [0.972, 0.951, 0.968, 0.959, 0.960]),
        ("transformer", [0.965, 0.949, 0.957, 0.951, 0.953]),
        ("rf", [0.934, 0.915, 0.931, 0.920, 0.925]),
    ];
    let user_auroc = per_user
        .iter()
        .flat_map(|(model, values)| {
            users.iter().zip(values).map(|(user, auroc)| UserScore {
                model: (*model).to_owned(),
                user: (*user).to_owned(),
                auroc: *auroc,
                seed: None,
            })
        })
        .collect();

    let mut offset_curves = Vec::new();
    for offset in -60..=60 {
        let o = f64::from(offset);
        let model_curve = |peak: f64, future: f64, past: f64| {
            let d = o + 10.0;
            if d <= 0.0 {
                peak - past * (d / 50.0).powi(2)
            } else {
                peak - future * (d / 70.0).powf(1.4)
            }
        };
        let tcn = model_curve(0.976, 0.06, 0.012);
        let tf = model_curve(0.970, 0.058, 0.014) + 0.002 * (o / 9.0).sin();
        let repeat = |at_k: f64, loss: f64| at_k - loss * (o.abs() / 60.0).powf(0.9);
        for (model, kind, auroc, band) in [
            ("tcn", CurveKind::Model, tcn, 0.012),
            ("transformer", CurveKind::Model, tf, 0.014),
            ("tcn", CurveKind::Repeat, repeat(0.962, 0.11), 0.0),
            ("transformer", CurveKind::Repeat, repeat(0.955, 0.11), 0.0),
            ("rf", CurveKind::Repeat, repeat(0.925, 0.10), 0.0),
        ] {
            offset_curves.push(CurvePoint {
                model: model.to_owned(),
                offset,
                auroc,
                kind,
                ci_low: (band > 0.0).then_some(auroc - band),
                ci_high: (band > 0.0).then_some((auroc + band).min(1.0)),
            });
        }
    }

    let mut confusion = Vec::new();
    let classes = ["SA", "LG", "SD"];
    for (model, recall) in [("tcn", [0.93, 0.985, 0.92]), ("rf", [0.84, 0.97, 0.82])] {
        for (i, truth) in classes.iter().enumerate() {
            let total: f64 = [4100.0, 21800.0, 3900.0][i];
            for (j, predicted) in classes.iter().enumerate() {
                let share = if i == j {
                    recall[i]
                } else if j == 1 {
                    (1.0 - recall[i]) * 0.8
                } else {
                    (1.0 - recall[i]) * if i == 1 { 0.5 } else { 0.2 }
                };
                confusion.push(ConfusionCell {
                    model: model.to_owned(),
                    truth: (*truth).to_owned(),
                    predicted: (*predicted).to_owned(),
                    count: (total * share).round() as u64,
                });
            }
        }
    }

    let days = [
        ("ground-truth", [0.905, 0.941, 0.958]),
        ("self-label", [0.905, 0.922, 0.933]),
        ("thresholded", [0.905, 0.927, 0.940]),
    ]
    .iter()
    .flat_map(|(arm, means)| {
        // Five new users × six orderings per day, scattered around the arm's mean.
        let users = &users;
        means.iter().enumerate().flat_map(move |(day, mean)| {
            users.iter().enumerate().flat_map(move |(u, user)| {
                (0..6).map(move |ordering| DayRun {
                    model: "tcn".to_owned(),
                    arm: (*arm).to_owned(),
                    day: day as i64,
                    user: (*user).to_owned(),
                    ordering: Some(ordering),
                    seed: Some(0),
                    auroc: mean + 0.006 * (u as f64 - 2.0) + 0.002 * (ordering as f64 - 2.5),
                    n_classes: Some(3),
                })
            })
        })
    })
    .collect();

    // The suit pipeline replayed offline (`gaitcast suit eval`): the TCN's three seeds per user.
    let suit = users
        .iter()
        .zip([
            (0.91, 0.42, 3u64),
            (0.87, 0.61, 5),
            (0.93, 0.35, 1),
            (0.84, 0.78, 7),
            (0.89, 0.50, 2),
        ])
        .map(|(user, (accuracy, latency, missed))| {
            let steps = 3 * (310 + (rng.next() * 60.0) as u64);
            SuitUserRow {
                model: "tcn".to_owned(),
                user: (*user).to_owned(),
                steps,
                scored: steps - 3 * (2 + (rng.next() * 8.0) as u64),
                accuracy: Some(accuracy),
                switches: 3 * 24,
                missed,
                latency_median_s: Some(latency),
                latency_mean_s: Some(latency + 0.08 + rng.noise(0.03)),
                n_models: 3,
                eval_id: Some("5a17e0c2d41b9f08".to_owned()),
                steady: steps * 8 / 10,
                steady_correct: (steps as f64 * 0.8 * (accuracy + 0.03)) as u64,
                transition_steps: 3 * 3 * 24,
                transition_correct: (3.0 * 3.0 * 24.0 * (accuracy - 0.12)) as u64,
                with_first_step: 3 * 24,
                before: 3 * 24 * 2 / 5 - missed,
                lag_median_steps: Some(if latency < 0.5 { 0.0 } else { 1.0 }),
                lag_median_s: Some(latency - 0.55),
            }
        })
        .collect();
    let suit_transitions: Vec<SuitTransitionRow> = users
        .iter()
        .enumerate()
        .flat_map(|(u, user)| {
            [
                ("LG>SA", 0.78),
                ("SA>LG", 0.84),
                ("LG>SD", 0.71),
                ("SD>LG", 0.8),
            ]
            .into_iter()
            .enumerate()
            .map(move |(t, (transition, acc))| {
                let steps = 3 * 18;
                let shift = (u as f64 - 2.0) * 0.02 + t as f64 * 0.01;
                SuitTransitionRow {
                    model: "tcn".to_owned(),
                    user: (*user).to_owned(),
                    transition: transition.to_owned(),
                    steps,
                    correct: (steps as f64 * (acc + shift)) as u64,
                    switches: 18,
                    before: 6 + (u as u64 + t as u64) % 4,
                    lag_median_steps: Some(((u + t) % 2) as f64),
                    lag_median_s: Some(-0.1 + 0.1 * ((u + t) % 3) as f64),
                }
            })
        })
        .collect();
    let suit_lags = [
        ("-2", 9u64, -0.9),
        ("-1", 51, -0.45),
        ("0", 142, 0.05),
        ("1", 88, 0.52),
        ("2", 39, 1.1),
        ("3", 20, 1.9),
        ("missed", 18, f64::NAN),
    ]
    .into_iter()
    .map(|(bin, switches, lag)| SuitLagRow {
        model: "tcn".to_owned(),
        bin: bin.to_owned(),
        switches,
        lag_median_s: lag.is_finite().then_some(lag),
    })
    .collect();

    ExperimentData {
        name: "sample-target-window".to_owned(),
        description: Some(
            "Estimation in a time window: AUROC per target-window offset for TCN, Transformer \
             and the RF repeat baseline, leave-one-user-out (sample data)."
                .to_owned(),
        ),
        spec_yaml: SPEC.to_owned(),
        code_version: "v0.1.0-42-g25fed1c".to_owned(),
        dataset: "data/synthetic-v1".to_owned(),
        dataset_fingerprint:
            "sha256:3f9a0c7be1d24c55a86e0f4b7d2a91c0e3b5f6a7d8c9e0f1a2b3c4d5e6f7a8b9".to_owned(),
        synthetic: true,
        generated_at: Some("2025-01-01T00:00:00Z".to_owned()),
        runs,
        user_auroc,
        comparisons: vec![
            DeclaredComparison {
                model: "tcn".to_owned(),
                against: "rf".to_owned(),
                alternative: gaitcast_eval::Alternative::Greater,
                metric: "auroc".to_owned(),
                offset: 0,
                claim: None,
            },
            DeclaredComparison {
                model: "transformer".to_owned(),
                against: "rf".to_owned(),
                alternative: gaitcast_eval::Alternative::Greater,
                metric: "auroc".to_owned(),
                offset: 0,
                claim: None,
            },
        ],
        offset_curves,
        rate_hz,
        delta: Some(-10),
        confusion,
        timeline: Some(timeline(&mut rng, rate_hz)),
        days,
        train_curves,
        suit,
        suit_transitions,
        suit_lags,
        ..Default::default()
    }
}

/// 14 s of one sequence: level ground, stairs up, level ground, stairs down.
fn timeline(rng: &mut Rng, rate_hz: f64) -> Timeline {
    let n = (14.0 * rate_hz) as usize;
    let t: Vec<f64> = (0..n).map(|i| i as f64 / rate_hz).collect();
    let class_at = |s: f64| {
        if s < 4.5 {
            1
        } else if s < 8.6 {
            0
        } else if s < 10.4 {
            1
        } else {
            2
        }
    };
    let labels: Vec<Option<usize>> = t.iter().map(|&s| Some(class_at(s))).collect();
    let amplitude = [38.0, 25.0, 20.0];
    let offset = [18.0, 8.0, 4.0];
    let mut left = Vec::with_capacity(n);
    let mut right = Vec::with_capacity(n);
    for &s in &t {
        let c = class_at(s);
        let phase = 2.0 * PI * 0.95 * s;
        left.push(offset[c] + amplitude[c] * phase.sin() + rng.noise(0.8));
        right.push(offset[c] + amplitude[c] * (phase + PI).sin() + rng.noise(0.8));
    }
    // The estimate at k lags the truth by about 0.3 s, with a short mistake.
    let estimates: Vec<Option<usize>> = t
        .iter()
        .map(|&s| {
            if s < 1.9 {
                None
            } else if (6.2..6.5).contains(&s) {
                Some(1)
            } else {
                Some(class_at(s - 0.3))
            }
        })
        .collect();
    let k = (7.0 * rate_hz) as usize;
    let offsets: Vec<i32> = (-60..=60).collect();
    let probs = offsets
        .iter()
        .map(|&o| {
            let s = t[k] + f64::from(o) / rate_hz;
            let truth = class_at(s);
            // Confident about the recent past, less sure about the far future.
            let certainty = if o <= 0 {
                0.92
            } else {
                0.92 - 0.5 * f64::from(o) / 60.0
            };
            (0..3)
                .map(|c| {
                    if c == truth {
                        certainty
                    } else {
                        (1.0 - certainty) / 2.0
                    }
                })
                .collect()
        })
        .collect();
    Timeline {
        model: "tcn".to_owned(),
        user: Some("03".to_owned()),
        sequence: Some("03-07".to_owned()),
        t,
        signals: vec![
            Signal {
                name: "left_thigh_angle".to_owned(),
                unit: Some("deg".to_owned()),
                values: left,
            },
            Signal {
                name: "right_thigh_angle".to_owned(),
                unit: Some("deg".to_owned()),
                values: right,
            },
        ],
        k,
        input_window: 57,
        labels,
        estimates,
        window_probs: Some(WindowProbs { offsets, probs }),
        step_probs: Vec::new(),
    }
}
