//! Tests of fine-tuning from a trained model.

use super::*;
use crate::tcn::TcnConfig;
use crate::testutil::{features, toy_sequence};
use crate::transformer::TransformerConfig;

use super::tests::{refs, small_tcn};

/// The unit tests' quick training settings, at 3 epochs.
fn quick() -> TrainConfig {
    super::tests::quick().with_max_epochs(3)
}

/// The toy data of four users, and a start model trained on it.
fn start() -> (Vec<Sequence>, TrainedModel) {
    let seqs: Vec<Sequence> = (0..4)
        .map(|i| toy_sequence(&format!("t{i}"), &format!("u{}", i % 2), 400, i))
        .collect();
    let model = Training::new(&small_tcn(), &features(), &refs(&seqs), &[], &quick())
        .run()
        .expect("trains")
        .model;
    (seqs, model)
}

/// A new user whose signals read differently: larger swings, shifted by `offset` degrees.
fn new_user(user: &str, count: u64, offset: f32) -> Vec<Sequence> {
    (0..count)
        .map(|i| {
            let mut s = toy_sequence(&format!("{user}-{i}"), user, 400, 100 + i);
            for col in &mut s.columns {
                for v in col.iter_mut() {
                    *v = 1.4 * *v + offset;
                }
            }
            s
        })
        .collect()
}

/// Mean cross-entropy of `model` over every (step, offset) target of `seqs`, evaluated
/// without dropout or augmentation.
fn loss_on(model: &TrainedModel, seqs: &[Sequence]) -> f64 {
    let half = model.meta.architecture.target_half() as isize;
    let (mut sum, mut count) = (0f64, 0usize);
    for s in seqs {
        let p = model.predict_sequence(s).expect("predicts");
        let w = (2 * half + 1) as usize;
        for t in 0..s.len() {
            for o in -half..=half {
                if let Some(c) = gaitcast_data::window::label_at(&s.labels, t, o) {
                    let i = (t * w + (o + half) as usize) * 3 + c.index();
                    sum -= f64::from(p[i].max(1e-12)).ln();
                    count += 1;
                }
            }
        }
    }
    sum / count as f64
}

/// Every parameter value of a model's network, in visiting order.
fn weights(model: &TrainedModel) -> Vec<f32> {
    struct Collect(Vec<f32>);
    impl burn::module::ModuleVisitor for Collect {
        fn visit_float<const D: usize>(&mut self, p: &burn::module::Param<Tensor<D>>) {
            self.0.extend(
                p.val()
                    .into_data()
                    .try_to_vec::<f32>()
                    .expect("f32 parameters"),
            );
        }
    }
    let mut c = Collect(Vec::new());
    match &model.network {
        Network::Tcn(n) => n.visit(&mut c),
        Network::Transformer(n) => n.visit(&mut c),
    }
    c.0
}

#[test]
fn fine_tuning_with_no_step_or_no_learning_rate_keeps_the_weights() {
    let (_, model) = start();
    let data = new_user("n", 2, 5.0);
    let d = refs(&data);
    let before = weights(&model);
    // A learning rate of 0 (weight decay included: AdamW scales it by the rate) and no
    // validation: the last epoch's weights, which are the start's.
    let zero_lr = Training::new(&small_tcn(), &features(), &d, &[], &quick().with_lr(0.0))
        .from(&model)
        .run()
        .expect("fine-tunes");
    assert_eq!(zero_lr.log.epochs.len(), 3);
    assert!(zero_lr.log.epochs.iter().all(|e| e.steps > 0));
    assert_eq!(weights(&zero_lr.model), before);
    assert_eq!(
        zero_lr.model.predict_sequence(&data[0]).expect("predicts"),
        model.predict_sequence(&data[0]).expect("predicts")
    );
    // No epoch at all: the start, with or without validation.
    for val in [vec![], vec![&data[1]]] {
        let none = Training::new(
            &small_tcn(),
            &features(),
            &d[..1],
            &val,
            &quick().with_max_epochs(0),
        )
        .from(&model)
        .run()
        .expect("fine-tunes");
        assert!(none.log.epochs.is_empty());
        assert_eq!(none.log.best_epoch, Some(0));
        assert_eq!(none.log.start.is_some(), !val.is_empty());
        assert_eq!(weights(&none.model), before);
    }
    // Plain training still refuses both.
    assert!(
        Training::new(&small_tcn(), &features(), &d, &[], &quick().with_lr(0.0))
            .run()
            .is_err()
    );
    assert!(
        Training::new(
            &small_tcn(),
            &features(),
            &d,
            &[],
            &quick().with_max_epochs(0)
        )
        .run()
        .is_err()
    );
    assert!(
        Training::new(&small_tcn(), &features(), &d, &[], &quick().with_lr(-1e-3))
            .from(&model)
            .run()
            .is_err()
    );
}

#[test]
fn fine_tuning_lowers_the_loss_on_new_data_and_keeps_the_normalisation() {
    let (old, model) = start();
    let data = new_user("n", 3, 12.0);
    let cfg = quick().with_max_epochs(4).with_lr(3e-3);
    let tuned = Training::new(&small_tcn(), &features(), &refs(&data), &[], &cfg)
        .from(&model)
        .run()
        .expect("fine-tunes");
    let (before, after) = (loss_on(&model, &data), loss_on(&tuned.model, &data));
    assert!(
        after < 0.9 * before,
        "loss on the new user {before} → {after}"
    );
    // The inputs are read as the start read them, not refitted on the new user.
    assert_eq!(tuned.model.meta.normalization, model.meta.normalization);
    assert_ne!(
        tuned.model.meta.normalization,
        Normalization::fit(&refs(&data), &features()).expect("fits")
    );
    assert_eq!(
        model.meta.normalization,
        Normalization::fit(&refs(&old), &features()).expect("fits")
    );
    // The summary says where it came from, and survives the artifact round trip.
    let summary = tuned.model.meta.training.as_ref().expect("summary");
    assert_eq!(summary.train_users, vec!["n"]);
    assert_eq!(summary.config, cfg);
    let from = summary.fine_tuned_from.as_ref().expect("fine-tuned");
    assert_eq!(from.training.as_deref(), model.meta.training.as_ref());
    assert!(
        model
            .meta
            .training
            .as_ref()
            .expect("start summary")
            .fine_tuned_from
            .is_none()
    );
    let dir = tempfile::tempdir().expect("temp dir");
    tuned.model.save(dir.path()).expect("saves");
    let loaded = TrainedModel::load(dir.path()).expect("loads");
    assert_eq!(loaded.meta, tuned.model.meta);
    // A loaded model fine-tunes like the one in memory (same weights, same seed).
    let again = Training::new(&small_tcn(), &features(), &refs(&data), &[], &cfg)
        .from(&loaded)
        .run()
        .expect("fine-tunes a loaded model");
    let twice = Training::new(&small_tcn(), &features(), &refs(&data), &[], &cfg)
        .from(&tuned.model)
        .run()
        .expect("fine-tunes again");
    assert_eq!(weights(&again.model), weights(&twice.model));
    assert_eq!(
        again
            .model
            .meta
            .training
            .as_ref()
            .expect("summary")
            .fine_tuned_from
            .as_ref()
            .and_then(|f| f.training.as_ref())
            .and_then(|t| t.fine_tuned_from.as_ref())
            .map(|f| f.training.is_some()),
        Some(true),
        "a chain of fine-tunes keeps its history"
    );
}

#[test]
fn fine_tuning_is_deterministic_and_stops_early_on_the_start() {
    let (_, model) = start();
    let data = new_user("n", 2, 5.0);
    let val = new_user("v", 1, 5.0);
    let cfg = quick().with_max_epochs(2).with_augment(
        AugmentConfig::new()
            .with_angle_offset_deg(5.0)
            .with_gain(0.1),
    );
    let run = |seed: u64| {
        let out = Training::new(
            &small_tcn(),
            &features(),
            &refs(&data),
            &refs(&val),
            &cfg.clone().with_seed(seed),
        )
        .from(&model)
        .run()
        .expect("fine-tunes");
        let losses: Vec<f64> = out.log.epochs.iter().map(|e| e.train_loss).collect();
        (losses, out.log.start, weights(&out.model))
    };
    let a = run(3);
    assert_eq!(a, run(3));
    assert_ne!(a.0, run(4).0);
    assert!(a.1.and_then(|s| s.val_loss).is_some(), "start evaluated");
    // No epoch can beat the start by 1e9: stop after `patience` epochs, keep the start.
    let stopped = Training::new(
        &small_tcn(),
        &features(),
        &refs(&data),
        &refs(&val),
        &quick()
            .with_min_delta(1e9)
            .with_patience(2)
            .with_max_epochs(10),
    )
    .from(&model)
    .run()
    .expect("fine-tunes");
    assert!(stopped.log.stopped_early);
    assert_eq!(stopped.log.epochs.len(), 2);
    assert_eq!(stopped.log.best_epoch, Some(0));
    assert!(stopped.log.epochs.iter().all(|e| !e.best));
    assert_eq!(weights(&stopped.model), weights(&model));
    let summary = stopped.model.meta.training.as_ref().expect("summary");
    assert_eq!(summary.best_epoch, Some(0));
    assert_eq!(
        summary.best_val_loss,
        stopped.log.start.and_then(|s| s.val_loss)
    );
    // An improving fine-tune keeps a later epoch.
    let improving = Training::new(
        &small_tcn(),
        &features(),
        &refs(&data),
        &refs(&val),
        &quick().with_max_epochs(3),
    )
    .from(&model)
    .run()
    .expect("fine-tunes");
    assert_ne!(improving.log.best_epoch, Some(0));
}

#[test]
fn fine_tuning_refuses_another_architecture_or_other_features() {
    let (_, model) = start();
    let data = new_user("n", 1, 0.0);
    let d = refs(&data);
    let other = Architecture::Tcn(
        TcnConfig::new(2)
            .with_channels(vec![8, 8, 16])
            .with_target_half(5),
    );
    let err = Training::new(&other, &features(), &d, &[], &quick())
        .from(&model)
        .run()
        .expect_err("arch");
    assert!(matches!(err, ModelError::Config(_)), "{err}");
    assert!(err.to_string().contains("cannot fine-tune"), "{err}");
    let tf = Architecture::Transformer(TransformerConfig::new(2).with_target_half(5));
    assert!(
        Training::new(&tf, &features(), &d, &[], &quick())
            .from(&model)
            .run()
            .is_err()
    );
    let half = Architecture::Tcn(
        TcnConfig::new(2)
            .with_channels(vec![8, 8, 8])
            .with_target_half(7),
    );
    assert!(
        Training::new(&half, &features(), &d, &[], &quick())
            .from(&model)
            .run()
            .is_err()
    );
    // Same count, other order: the start would read the columns swapped.
    let swapped: Vec<String> = features().into_iter().rev().collect();
    let err = Training::new(&small_tcn(), &swapped, &d, &[], &quick())
        .from(&model)
        .run()
        .expect_err("order");
    assert!(matches!(err, ModelError::Input(_)), "{err}");
    let one = vec!["left_thigh_angle".to_string()];
    assert!(
        Training::new(&small_tcn(), &one, &d, &[], &quick())
            .from(&model)
            .run()
            .is_err()
    );
    // The data lacks a feature, or runs at another rate.
    let mut renamed = data[0].clone();
    renamed.feature_names[1] = "right_shank_angle".into();
    assert!(
        Training::new(&small_tcn(), &features(), &[&renamed], &[], &quick())
            .from(&model)
            .run()
            .is_err()
    );
    let mut fast = data[0].clone();
    fast.rate_hz = 60.0;
    let err = Training::new(&small_tcn(), &features(), &[&fast], &[], &quick())
        .from(&model)
        .run()
        .expect_err("rate");
    assert!(err.to_string().contains("Hz"), "{err}");
}

#[test]
fn a_transformer_fine_tunes_too() {
    let seqs: Vec<Sequence> = (0..2)
        .map(|i| toy_sequence(&format!("t{i}"), "u0", 300, i))
        .collect();
    let arch = Architecture::Transformer(super::tests::small_transformer());
    let cfg = TrainConfig::transformer()
        .with_batch_size(2)
        .with_lr(3e-3)
        .with_max_epochs(1)
        .with_max_steps_per_epoch(Some(3));
    let model = Training::new(&arch, &features(), &refs(&seqs), &[], &cfg)
        .run()
        .expect("trains")
        .model;
    let data = new_user("n", 1, 5.0);
    let kept = Training::new(
        &arch,
        &features(),
        &refs(&data),
        &[],
        &cfg.clone().with_lr(0.0),
    )
    .from(&model)
    .run()
    .expect("fine-tunes");
    assert_eq!(weights(&kept.model), weights(&model));
    let moved = Training::new(&arch, &features(), &refs(&data), &[], &cfg)
        .from(&model)
        .run()
        .expect("fine-tunes");
    assert_ne!(weights(&moved.model), weights(&model));
    assert_eq!(moved.model.meta.normalization, model.meta.normalization);
}
