//! Tests of the Random Forest: semantics, determinism, features, serde.

use super::grow::threshold;
use super::*;
use gaitcast_data::{Class, Label, Sequence, UserId};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A random two-feature, three-class problem with overlapping classes.
fn noisy_problem(n: usize, seed: u64) -> (Vec<f32>, Vec<usize>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut x = Vec::with_capacity(n * 3);
    let mut y = Vec::with_capacity(n);
    for _ in 0..n {
        let c = rng.random_range(0..3usize);
        let centre = [0.0f32, 1.0, 2.0][c];
        x.push(centre + rng.random_range(-1.0f32..1.0));
        x.push(rng.random_range(-1.0f32..1.0) - centre);
        // A coarse feature with many ties.
        x.push((rng.random_range(0.0f32..4.0) + centre).floor());
        y.push(c);
    }
    (x, y)
}

fn small_params() -> ForestParams {
    ForestParams::default().n_trees(20).n_threads(Some(2))
}

fn sequence(columns: Vec<Vec<f32>>, labels: Vec<Label>) -> Sequence {
    let n = labels.len();
    Sequence {
        id: "s".into(),
        user: UserId::new("u1").expect("valid id"),
        condition: "test".into(),
        rate_hz: 30.0,
        feature_names: (0..columns.len()).map(|i| format!("sig{i}")).collect(),
        columns,
        labels,
        activity: vec![0; n],
    }
}

#[test]
fn probabilities_sum_to_one() {
    let (x, y) = noisy_problem(600, 1);
    let forest = small_params()
        .check()
        .expect("valid")
        .fit(&x, 3, &y)
        .expect("fits");
    let (xt, _) = noisy_problem(200, 2);
    let p = forest.predict_proba(&xt).expect("predicts");
    assert_eq!(p.len(), 200 * 3);
    for row in p.chunks_exact(3) {
        let s: f32 = row.iter().sum();
        assert!((s - 1.0).abs() < 1e-5, "row sums to {s}");
        assert!(row.iter().all(|&v| (0.0..=1.0).contains(&v)));
    }
    // Mixed leaves give graded probabilities, not only votes.
    assert!(p.iter().any(|&v| v > 0.05 && v < 0.95));
}

#[test]
fn deterministic_for_a_seed_and_equal_across_thread_counts() {
    let (x, y) = noisy_problem(800, 3);
    let (xt, _) = noisy_problem(3000, 4);
    let fit = |threads, seed| {
        small_params()
            .n_threads(Some(threads))
            .seed(seed)
            .check()
            .expect("valid")
            .fit(&x, 3, &y)
            .expect("fits")
    };
    let a = fit(1, 7);
    let proba_a = a.predict_proba(&xt).expect("predicts");
    for threads in [1, 2, 3, 8] {
        let mut b = fit(threads, 7);
        // Thread count is a runtime setting; compare the trees.
        assert_eq!(a.trees(), b.trees(), "{threads} threads");
        b.set_threads(Some(threads)).expect("valid");
        let proba_b = b.predict_proba(&xt).expect("predicts");
        assert!(
            proba_a
                .iter()
                .zip(&proba_b)
                .all(|(p, q)| p.to_bits() == q.to_bits())
        );
    }
    let c = fit(2, 8);
    assert_ne!(a.trees(), c.trees(), "another seed grows other trees");
    // The first trees of a larger forest are the smaller forest.
    let big = small_params()
        .n_trees(30)
        .seed(7)
        .check()
        .expect("valid")
        .fit(&x, 3, &y)
        .expect("fits");
    assert_eq!(&big.trees()[..20], a.trees());
}

#[test]
fn a_separable_problem_is_learnt_perfectly() {
    // Class by the interval of either feature, with a gap between classes.
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let make = |rng: &mut ChaCha8Rng, n| {
        let mut x = Vec::new();
        let mut y = Vec::new();
        for _ in 0..n {
            let c = rng.random_range(0..3usize);
            x.push(-(c as f32) * 10.0 - rng.random_range(0.0f32..8.0));
            x.push(c as f32 * 10.0 + rng.random_range(0.0f32..8.0));
            y.push(c);
        }
        (x, y)
    };
    let (x, y) = make(&mut rng, 500);
    let forest = ForestParams::default()
        .n_trees(25)
        .check()
        .expect("valid")
        .fit(&x, 2, &y)
        .expect("fits");
    assert_eq!(forest.predict(&x).expect("predicts"), y);
    let (xt, yt) = make(&mut rng, 500);
    assert_eq!(forest.predict(&xt).expect("predicts"), yt);
    // Grown to single rows, every leaf is pure and so is every vote.
    let pure = ForestParams::default()
        .n_trees(25)
        .min_samples_leaf(1)
        .check()
        .expect("valid")
        .fit(&x, 2, &y)
        .expect("fits");
    let p = pure.predict_proba(&xt).expect("predicts");
    for (row, &c) in p.chunks_exact(3).zip(&yt) {
        assert_eq!(row[c], 1.0, "{row:?} for class {c}");
    }
}

#[test]
fn an_xor_is_learnt_by_one_full_tree() {
    // Needs two levels of splits on different features.
    let x = [0.0f32, 0.0, 0.0, 1.0, 1.0, 0.0, 1.0, 1.0];
    let y = [0usize, 1, 1, 0];
    let forest = ForestParams::default()
        .n_trees(1)
        .bootstrap(false)
        .min_samples_leaf(1)
        .max_features(MaxFeatures::All)
        .n_classes(2)
        .check()
        .expect("valid")
        .fit(&x, 2, &y)
        .expect("fits");
    assert_eq!(forest.predict(&x).expect("predicts"), y);
    assert_eq!(forest.trees()[0].n_leaves(), 4);
    assert_eq!(forest.trees()[0].depth(), 2);
    // Midpoint thresholds.
    assert!(forest.trees()[0].threshold.contains(&0.5));
}

#[test]
fn features_of_a_known_window_equal_hand_computed_values() {
    let a = vec![1.0f32, 2.0, 4.0, 8.0, -1.0];
    let b = vec![0.0f32, 0.0, 3.0, 3.0, 3.0];
    let labels = vec![Label::Class(Class::LG); 5];
    let seq = sequence(vec![a, b], labels);
    let (x, steps) = window_features(&seq, &[0, 1], 3);
    assert_eq!(steps, vec![2, 3, 4]);
    assert_eq!(x.len(), 3 * 12);
    // Step 2, signal 0: [1, 2, 4].
    let mean = 7.0f64 / 3.0;
    let std = (((1.0 - mean).powi(2) + (2.0 - mean).powi(2) + (4.0 - mean).powi(2)) / 3.0).sqrt();
    let expect = [1.0, 4.0, 1.0, 4.0, mean as f32, std as f32];
    assert_eq!(&x[0..6], &expect);
    // Step 2, signal 1: [0, 0, 3]: std = sqrt(2) exactly.
    assert_eq!(&x[6..12], &[0.0, 3.0, 0.0, 3.0, 1.0, 2.0f32.sqrt()]);
    // Step 4, signal 0: [4, 8, -1]: mean 11/3, std sqrt(((1/3)² + (13/3)² + (14/3)²) / 3).
    let std4 =
        (((1.0f64 / 3.0).powi(2) + (13.0f64 / 3.0).powi(2) + (14.0f64 / 3.0).powi(2)) / 3.0).sqrt();
    assert_eq!(
        &x[24..30],
        &[4.0, -1.0, -1.0, 8.0, (11.0f64 / 3.0) as f32, std4 as f32]
    );
    // Signal order follows the selection.
    let (x10, _) = window_features(&seq, &[1, 0], 3);
    assert_eq!(&x10[0..6], &x[6..12]);
    assert_eq!(
        feature_names(&seq, &[1])[..2],
        ["sig1_first".to_string(), "sig1_last".to_string()]
    );

    // The paper's 60-sample window on a ramp 0..=59: mean 29.5, std sqrt((60² − 1) / 12).
    let ramp: Vec<f32> = (0..70).map(|i| i as f32).collect();
    let seq = sequence(vec![ramp], vec![Label::Class(Class::SA); 70]);
    let (x, steps) = window_features(&seq, &[0], PAPER_WINDOW);
    assert_eq!(steps.first(), Some(&59));
    assert_eq!(steps.len(), 11);
    let std = ((3600.0f64 - 1.0) / 12.0).sqrt() as f32;
    assert_eq!(&x[0..6], &[0.0, 59.0, 0.0, 59.0, 29.5, std]);
    assert_eq!(&x[60..66], &[10.0, 69.0, 10.0, 69.0, 39.5, std]);
    // A NaN poisons every statistic but the ends that are not NaN.
    let mut gap: Vec<f32> = (0..5).map(|i| i as f32).collect();
    gap[2] = f32::NAN;
    let seq_nan = sequence(vec![gap], vec![Label::Class(Class::SA); 5]);
    let (x, _) = window_features(&seq_nan, &[0], 5);
    assert_eq!(&x[0..2], &[0.0, 4.0]);
    assert!(x[2..6].iter().all(|v| v.is_nan()));
    // Too short a sequence gives no rows.
    assert!(window_features(&seq, &[0], 71).1.is_empty());
}

#[test]
fn labelled_windows_skip_excluded_steps() {
    let col: Vec<f32> = (0..10).map(|i| i as f32).collect();
    let mut labels = vec![Label::Class(Class::SD); 10];
    labels[5] = Label::Excluded;
    labels[0] = Label::Excluded; // inside windows, never a target anyway
    let s1 = sequence(vec![col.clone()], labels);
    let s2 = sequence(vec![col[..3].to_vec()], vec![Label::Class(Class::SA); 3]);
    let set = labelled_windows([&s1, &s2], &[0], 4).expect("builds");
    // s1: steps 3..=9 without 5; s2: too short.
    assert_eq!(set.len(), 6);
    assert_eq!(set.y, vec![Class::SD.index(); 6]);
    assert_eq!(
        set.origin.iter().map(|o| o.step).collect::<Vec<_>>(),
        vec![3, 4, 6, 7, 8, 9]
    );
    assert_eq!(set.n_features, 6);
    assert_eq!(&set.x[12..18], &window_features(&s1, &[0], 4).0[18..24]);
    assert_eq!(set.class_counts(), [0, 0, 6]);

    assert!(matches!(
        labelled_windows([&s1], &[1], 4),
        Err(ForestError::Sequence { .. })
    ));
    assert!(matches!(
        labelled_windows([&s1], &[0], 0),
        Err(ForestError::Window(_))
    ));
    assert!(matches!(
        labelled_windows([&s1], &[], 4),
        Err(ForestError::Window(_))
    ));
    let mut renamed = s1.clone();
    renamed.feature_names[0] = "other".into();
    assert!(matches!(
        labelled_windows([&s1, &renamed], &[0], 4),
        Err(ForestError::Sequence { .. })
    ));
    let mut short = s1.clone();
    short.columns[0].pop();
    assert!(matches!(
        labelled_windows([&short], &[0], 4),
        Err(ForestError::Sequence { .. })
    ));
}

#[test]
fn min_samples_leaf_and_max_depth_are_respected() {
    let (x, y) = noisy_problem(2000, 9);
    for msl in [1, 5, 40] {
        let forest = small_params()
            .min_samples_leaf(msl)
            .check()
            .expect("valid")
            .fit(&x, 3, &y)
            .expect("fits");
        for tree in forest.trees() {
            assert!(
                tree.leaf_samples().iter().all(|&s| s as usize >= msl),
                "msl {msl}"
            );
            // Every distinct in-bag row is in exactly one leaf.
            let total: u32 = tree.leaf_samples().iter().sum();
            assert!(total as usize <= 2000 && total > 1000);
            assert!(tree.n_leaves() <= total as usize / msl);
        }
    }
    let forest = small_params()
        .max_depth(Some(3))
        .check()
        .expect("valid")
        .fit(&x, 3, &y)
        .expect("fits");
    assert!(
        forest
            .trees()
            .iter()
            .all(|t| t.depth() <= 3 && t.n_leaves() <= 8)
    );
    assert!(forest.trees().iter().any(|t| t.depth() == 3));
    // Without bootstrap every row lands in a leaf.
    let forest = small_params()
        .bootstrap(false)
        .check()
        .expect("valid")
        .fit(&x, 3, &y)
        .expect("fits");
    for tree in forest.trees() {
        assert_eq!(tree.leaf_samples().iter().sum::<u32>(), 2000);
    }
}

#[test]
fn serde_round_trip_is_exact() {
    let (x, y) = noisy_problem(1000, 11);
    let forest = small_params()
        .check()
        .expect("valid")
        .fit(&x, 3, &y)
        .expect("fits");
    let json = forest.to_json().expect("serialises");
    let back = RandomForest::from_json(&json).expect("loads");
    assert_eq!(back, forest);
    let (xt, _) = noisy_problem(500, 12);
    let (p, q) = (
        forest.predict_proba(&xt).expect("predicts"),
        back.predict_proba(&xt).expect("predicts"),
    );
    assert!(p.iter().zip(&q).all(|(a, b)| a.to_bits() == b.to_bits()));
    assert_eq!(back.to_json().expect("serialises"), json);
}

#[test]
fn damaged_json_is_refused() {
    let x = [0.0f32, 1.0, 2.0, 3.0];
    let y = [0usize, 0, 1, 1];
    let forest = ForestParams::default()
        .n_trees(2)
        .min_samples_leaf(1)
        .bootstrap(false)
        .check()
        .expect("valid")
        .fit(&x, 1, &y)
        .expect("fits");
    let json = forest.to_json().expect("serialises");
    let mut value: serde_json::Value = serde_json::from_str(&json).expect("json");
    // A child pointing back at the root would loop forever.
    value["trees"][0]["left"][0] = 0.into();
    assert!(matches!(
        RandomForest::from_json(&value.to_string()),
        Err(ForestError::Corrupt(_))
    ));
    let mut value: serde_json::Value = serde_json::from_str(&json).expect("json");
    value["trees"][1]["feature"][0] = 5.into();
    assert!(matches!(
        RandomForest::from_json(&value.to_string()),
        Err(ForestError::Corrupt(_))
    ));
    let mut value: serde_json::Value = serde_json::from_str(&json).expect("json");
    value["format"] = "other/9".into();
    assert!(RandomForest::from_json(&value.to_string()).is_err());
    assert!(matches!(
        RandomForest::from_json("{"),
        Err(ForestError::Json(_))
    ));
}

#[test]
fn bad_input_is_an_error() {
    let valid = small_params().check().expect("valid");
    assert!(matches!(
        valid.fit(&[], 2, &[]),
        Err(ForestError::EmptyData { .. })
    ));
    assert!(matches!(
        valid.fit(&[1.0, 2.0], 0, &[0]),
        Err(ForestError::NoFeatures { .. })
    ));
    assert!(matches!(
        valid.fit(&[1.0, 2.0, 3.0], 2, &[0]),
        Err(ForestError::RaggedRows { .. })
    ));
    assert!(matches!(
        valid.fit(&[1.0, 2.0, 3.0, 4.0], 2, &[0]),
        Err(ForestError::LengthMismatch { rows: 2, labels: 1 })
    ));
    assert!(matches!(
        valid.fit(&[1.0, f32::NAN, 3.0, 4.0], 2, &[0, 1]),
        Err(ForestError::NonFinite {
            row: 0,
            feature: 1,
            ..
        })
    ));
    assert!(matches!(
        valid.fit(&[1.0, 2.0, f32::INFINITY, 4.0], 2, &[0, 1]),
        Err(ForestError::NonFinite {
            row: 1,
            feature: 0,
            ..
        })
    ));
    assert!(matches!(
        valid.fit(&[1.0, 2.0, 3.0, 4.0], 2, &[0, 3]),
        Err(ForestError::LabelOutOfRange {
            row: 1,
            label: 3,
            ..
        })
    ));
    let too_many = small_params()
        .max_features(MaxFeatures::Count(3))
        .check()
        .expect("valid");
    assert!(matches!(
        too_many.fit(&[1.0, 2.0, 3.0, 4.0], 2, &[0, 1]),
        Err(ForestError::InvalidParam {
            name: "max_features",
            ..
        })
    ));
    for bad in [
        ForestParams::default().n_trees(0),
        ForestParams::default().min_samples_leaf(0),
        ForestParams::default().min_samples_split(1),
        ForestParams::default().max_depth(Some(0)),
        ForestParams::default().n_classes(1),
        ForestParams::default().max_features(MaxFeatures::Count(0)),
        ForestParams::default().n_threads(Some(0)),
    ] {
        assert!(matches!(bad.check(), Err(ForestError::InvalidParam { .. })));
    }

    let forest = valid.fit(&[1.0, 2.0, 3.0, 4.0], 2, &[0, 1]).expect("fits");
    assert!(matches!(
        forest.predict_proba(&[1.0, 2.0, 3.0]),
        Err(ForestError::RaggedRows {
            len: 3,
            n_features: 2,
            ..
        })
    ));
    assert!(matches!(
        forest.predict_proba(&[1.0, f32::NAN]),
        Err(ForestError::NonFinite { .. })
    ));
    assert!(matches!(
        forest.predict_proba(&[]),
        Err(ForestError::EmptyData { .. })
    ));
}

#[test]
fn one_class_and_constant_features_give_single_leaves() {
    let x = [1.0f32, 1.0, 1.0, 1.0, 1.0, 1.0];
    let forest = small_params()
        .check()
        .expect("valid")
        .fit(&x, 2, &[0, 1, 2])
        .expect("fits");
    assert!(forest.trees().iter().all(|t| t.n_nodes() == 1));
    let forest = small_params()
        .check()
        .expect("valid")
        .fit(&[0.0, 1.0, 2.0], 1, &[1, 1, 1])
        .expect("fits");
    assert_eq!(
        forest.predict_proba(&[5.0]).expect("predicts"),
        vec![0.0, 1.0, 0.0]
    );
}

#[test]
fn thresholds_are_midpoints_rounded_down() {
    assert_eq!(threshold(1.0, 2.0), 1.5);
    let lo = 1.0f32;
    let hi = lo.next_up();
    assert_eq!(threshold(lo, hi), lo);
    let (lo, hi) = (0.1f32, 0.3f32);
    let t = threshold(lo, hi);
    let mid = (f64::from(lo) + f64::from(hi)) / 2.0;
    assert!(f64::from(t) <= mid && f64::from(t.next_up()) > mid);
    assert!(lo <= t && t < hi);
}

#[test]
fn max_features_keeps_the_forms_forest_json_and_model_cards_hold() {
    // The forms written before the forest had its own type (it was the spec's): saved forests
    // and their model cards read the same.
    for (m, json, debug) in [
        (MaxFeatures::Sqrt, r#""sqrt""#, "Sqrt"),
        (MaxFeatures::Log2, r#""log2""#, "Log2"),
        (MaxFeatures::All, r#""all""#, "All"),
        (MaxFeatures::Count(3), r#"{"count":3}"#, "Count(3)"),
    ] {
        assert_eq!(serde_json::to_string(&m).expect("encodes"), json);
        assert_eq!(
            serde_json::from_str::<MaxFeatures>(json).expect("decodes"),
            m
        );
        assert_eq!(format!("{m:?}"), debug);
    }
    assert_eq!(MaxFeatures::Sqrt.resolve(10), Some(3));
    assert_eq!(MaxFeatures::Log2.resolve(10), Some(3));
    assert_eq!(MaxFeatures::Count(11).resolve(10), None);
}
