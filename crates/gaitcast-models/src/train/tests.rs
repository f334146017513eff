//! Tests of training: reproducibility, early stopping, validation splits, the fit check.

use super::*;
use crate::loss::target_window_loss;
use crate::tcn::TcnConfig;
use crate::testutil::{features, toy_sequence};
use crate::transformer::TransformerConfig;

pub(super) fn toy_data() -> (Vec<Sequence>, Vec<Sequence>) {
    let train = (0..4)
        .map(|i| toy_sequence(&format!("t{i}"), &format!("u{}", i % 2), 400, i))
        .collect();
    let val = vec![toy_sequence("v", "u9", 300, 99)];
    (train, val)
}

pub(super) fn small_tcn() -> Architecture {
    Architecture::Tcn(
        TcnConfig::new(2)
            .with_channels(vec![8, 8, 8])
            .with_target_half(5),
    )
}

/// The unit tests' small Transformer (per-window design): d_model 16, 2 heads, one layer each.
pub(super) fn small_transformer() -> TransformerConfig {
    TransformerConfig::new(2)
        .with_d_model(16)
        .with_n_heads(2)
        .with_d_ff(32)
        .with_encoder_layers(1)
        .with_decoder_layers(1)
        .with_target_half(5)
}

pub(super) fn quick() -> TrainConfig {
    TrainConfig::new()
        .with_crop_len(64)
        .with_batch_size(4)
        .with_lr(1e-2)
        .with_max_epochs(6)
        .with_patience(100)
}

pub(super) fn refs(s: &[Sequence]) -> Vec<&Sequence> {
    s.iter().collect()
}

/// The small TCN trained on the toy data with `cfg`, validated on the toy validation user.
fn train_toy(cfg: &TrainConfig) -> TrainOutcome {
    let (train_seqs, val_seqs) = toy_data();
    Training::new(
        &small_tcn(),
        &features(),
        &refs(&train_seqs),
        &refs(&val_seqs),
        cfg,
    )
    .run()
    .expect("trains")
}

#[test]
fn loss_falls_on_a_small_synthetic_problem() {
    let (train_seqs, val_seqs) = toy_data();
    let out = Training::new(
        &small_tcn(),
        &features(),
        &refs(&train_seqs),
        &refs(&val_seqs),
        &quick(),
    )
    .run()
    .expect("trains");
    let log = &out.log;
    assert_eq!(log.epochs.len(), 6);
    let first = &log.epochs[0];
    let last = &log.epochs[5];
    assert!(
        first.train_loss < 1.3,
        "starts near ln 3: {}",
        first.train_loss
    );
    assert!(
        last.train_loss < 0.8 * first.train_loss,
        "train loss {} → {}",
        first.train_loss,
        last.train_loss
    );
    let best = log
        .epochs
        .iter()
        .filter_map(|e| e.val_loss)
        .fold(f64::INFINITY, f64::min);
    assert!(best < first.val_loss.expect("validation"));
    let auroc = last.val_auroc0.expect("AUROC at offset 0");
    assert!(auroc > 0.6, "val AUROC {auroc}");
    // The summary and the normalisation come from the training users only.
    let summary = out.model.meta.training.as_ref().expect("summary");
    assert_eq!(summary.train_users, vec!["u0", "u1"]);
    assert_eq!(summary.val_users, vec!["u9"]);
    let norm = Normalization::fit(&refs(&train_seqs), &features()).expect("fits");
    assert_eq!(out.model.meta.normalization, norm);
    let probs = out.model.predict_sequence(&val_seqs[0]).expect("predicts");
    assert_eq!(probs.len(), 300 * 11 * 3);
    // The artifact keeps the training summary too.
    let dir = tempfile::tempdir().expect("temp dir");
    out.model.save(dir.path()).expect("saves");
    let loaded = TrainedModel::load(dir.path()).expect("loads");
    assert_eq!(loaded.meta, out.model.meta);
    assert_eq!(
        loaded.predict_sequence(&val_seqs[0]).expect("predicts"),
        probs
    );
}

#[test]
fn training_is_deterministic_for_a_seed() {
    let (train_seqs, val_seqs) = toy_data();
    let cfg = quick().with_max_epochs(2).with_augment(
        AugmentConfig::new()
            .with_angle_offset_deg(5.0)
            .with_gain(0.1),
    );
    let run = |seed: u64| {
        let out = Training::new(
            &small_tcn(),
            &features(),
            &refs(&train_seqs),
            &refs(&val_seqs),
            &cfg.clone().with_seed(seed),
        )
        .run()
        .expect("trains");
        let losses: Vec<(f64, Option<f64>)> = out
            .log
            .epochs
            .iter()
            .map(|e| (e.train_loss, e.val_loss))
            .collect();
        (
            losses,
            out.model.predict_sequence(&val_seqs[0]).expect("predicts"),
        )
    };
    let a = run(3);
    assert_eq!(a, run(3));
    assert_ne!(a.0, run(4).0);
}

#[test]
fn min_epochs_keeps_no_earlier_epoch_and_does_not_stop_before() {
    let (train_seqs, _) = toy_data();
    // No epoch beats the first eligible one by 1e9; with min_epochs 4 the first eligible
    // epoch is 4, so epochs 1..=3 always run and are never kept.
    let cfg = quick()
        .with_min_delta(1e9)
        .with_patience(2)
        .with_max_epochs(10)
        .with_min_epochs(4);
    let out = train_toy(&cfg);
    assert_eq!(out.log.best_epoch, Some(4));
    assert!(out.log.stopped_early);
    assert_eq!(out.log.epochs.len(), 6, "4, then patience 2");
    assert!(out.log.epochs.iter().take(3).all(|e| !e.best));
    let summary = out.model.meta.training.as_ref().expect("summary");
    assert_eq!(summary.best_epoch, Some(4));
    // min_epochs beyond max_epochs, or 0, is refused.
    for bad in [
        cfg.clone().with_min_epochs(11),
        cfg.clone().with_min_epochs(0),
    ] {
        let e = Training::new(&small_tcn(), &features(), &refs(&train_seqs), &[], &bad)
            .run()
            .expect_err("refused");
        assert!(e.to_string().contains("min_epochs"), "{e}");
    }
}

#[test]
fn a_share_of_every_users_sequences_is_held_out() {
    let seqs: Vec<Sequence> = (0..10)
        .map(|i| {
            let user = match i {
                0..=4 => "a",
                5..=8 => "b",
                _ => "c",
            };
            toy_sequence(&format!("s{i}"), user, 100, i)
        })
        .collect();
    let all = refs(&seqs);
    let (fit, val) = split_validation_share(&all, 0.2, 7).expect("splits");
    let count = |v: &[&Sequence], u: &str| v.iter().filter(|s| s.user.as_str() == u).count();
    // ⌈0.2 · 5⌉ = 1 of a's five, ⌈0.2 · 4⌉ = 1 of b's four, none of c's only one.
    assert_eq!(
        (count(&val, "a"), count(&val, "b"), count(&val, "c")),
        (1, 1, 0)
    );
    assert_eq!(fit.len() + val.len(), seqs.len());
    assert!(fit.iter().all(|f| !val.iter().any(|v| v.id == f.id)));
    // A large share still leaves every user one sequence to train on.
    let (fit9, val9) = split_validation_share(&all, 0.9, 7).expect("splits");
    assert_eq!((count(&val9, "a"), count(&fit9, "a")), (4, 1));
    assert_eq!(count(&fit9, "c"), 1);
    // Deterministic for a seed, and one user's draw ignores which other users are there.
    let (_, again) = split_validation_share(&all, 0.2, 7).expect("splits");
    assert_eq!(
        val.iter().map(|s| &s.id).collect::<Vec<_>>(),
        again.iter().map(|s| &s.id).collect::<Vec<_>>()
    );
    let only_a: Vec<&Sequence> = all
        .iter()
        .copied()
        .filter(|s| s.user.as_str() == "a")
        .collect();
    let (_, val_a) = split_validation_share(&only_a, 0.2, 7).expect("splits");
    let held_a: Vec<&String> = val
        .iter()
        .filter(|s| s.user.as_str() == "a")
        .map(|s| &s.id)
        .collect();
    assert_eq!(val_a.iter().map(|s| &s.id).collect::<Vec<_>>(), held_a);
    // Other seeds draw other sequences (some seed among a few must differ).
    assert!((0..8).any(|seed| {
        let (_, v) = split_validation_share(&all, 0.2, seed).expect("splits");
        v.iter().map(|s| &s.id).collect::<Vec<_>>() != val.iter().map(|s| &s.id).collect::<Vec<_>>()
    }));
    for bad in [0.0, 1.0, f64::NAN] {
        assert!(split_validation_share(&all, bad, 0).is_err());
    }
}

#[test]
fn the_per_user_validation_loss_is_the_mean_of_the_users_losses() {
    let (train_seqs, _) = toy_data();
    let model = Training::new(&small_tcn(), &features(), &refs(&train_seqs), &[], &quick())
        .run()
        .expect("trains")
        .model;
    // Two validation users of very different lengths: pooled, the long one dominates.
    let long = toy_sequence("long", "v1", 900, 41);
    let short = toy_sequence("short", "v2", 120, 42);
    // A fine-tune of 0 epochs only evaluates its starting weights on the validation set.
    let loss = |val: &[&Sequence], per_user: bool| {
        let cfg = quick().with_max_epochs(0).with_val_loss_per_user(per_user);
        Training::new(&small_tcn(), &features(), &refs(&train_seqs), val, &cfg)
            .from(&model)
            .run()
            .expect("evaluates")
            .log
            .start
            .and_then(|s| s.val_loss)
            .expect("a validation loss")
    };
    let (l_long, l_short) = (loss(&[&long], true), loss(&[&short], true));
    let per_user = loss(&[&long, &short], true);
    let pooled = loss(&[&long, &short], false);
    assert!(
        (per_user - (l_long + l_short) / 2.0).abs() < 1e-9,
        "{per_user} vs {l_long} {l_short}"
    );
    assert!((l_long - l_short).abs() > 1e-6, "the users differ");
    assert!(
        (pooled - per_user).abs() > 1e-9,
        "pooling weighs by targets"
    );
    let (lo, hi) = if l_long < l_short {
        (l_long, l_short)
    } else {
        (l_short, l_long)
    };
    assert!(lo <= pooled && pooled <= hi);
}

#[test]
fn a_model_that_did_not_learn_is_flagged() {
    // A learning rate far too small to move the weights: the loss stays at initialisation.
    let stuck = train_toy(&quick().with_lr(1e-12).with_max_epochs(1));
    let check = stuck
        .model
        .meta
        .training
        .as_ref()
        .and_then(|t| t.fit_check.clone())
        .expect("a fit check");
    assert!(!check.learned, "{check:?}");
    assert!(!check.reasons.is_empty());
    let learned = train_toy(&quick());
    let check = learned
        .model
        .meta
        .training
        .as_ref()
        .and_then(|t| t.fit_check.clone())
        .expect("check");
    assert!(check.learned, "{check:?}");
    assert!(learned.model.model_card().contains("fit check: learned"));
    assert!(stuck.model.model_card().contains("NOT LEARNED"));
}

#[test]
fn the_fit_check_judges_loss_against_the_constant_predictor_and_auroc() {
    // Class frequencies 1/2, 1/4, 1/4: entropy 1.5 ln 2.
    let p = Prepared {
        raw: vec![vec![0.0; 4]],
        targets: vec![1, 1, 0, 2, -1],
        len: 4,
    };
    let h = chance_loss(std::slice::from_ref(&p), 3);
    assert!((h - 1.5 * std::f64::consts::LN_2).abs() < 1e-12, "{h}");
    assert_eq!(chance_loss(&[], 3), 0.0);
    assert!(FitCheck::judge(h, Some(0.5 * h), Some(0.9)).learned);
    let by_loss = FitCheck::judge(h, Some(0.95 * h), Some(0.9));
    assert!(
        !by_loss.learned && by_loss.reasons.len() == 1,
        "{by_loss:?}"
    );
    let by_auroc = FitCheck::judge(h, Some(0.5 * h), Some(0.6));
    assert!(!by_auroc.learned && by_auroc.reasons[0].contains("AUROC"));
    // Nothing to judge: not flagged.
    assert!(FitCheck::judge(h, None, None).learned);
}

#[test]
fn early_stopping_returns_the_best_epoch() {
    let (train_seqs, val_seqs) = toy_data();
    // No later epoch can beat the first by 1e9: stop after `patience` more epochs and hand
    // back the first epoch's weights.
    let cfg = quick()
        .with_min_delta(1e9)
        .with_patience(2)
        .with_max_epochs(10);
    let stopped = Training::new(
        &small_tcn(),
        &features(),
        &refs(&train_seqs),
        &refs(&val_seqs),
        &cfg,
    )
    .run()
    .expect("trains");
    assert!(stopped.log.stopped_early);
    assert_eq!(stopped.log.epochs.len(), 3);
    assert_eq!(stopped.log.best_epoch, Some(1));
    let one = Training::new(
        &small_tcn(),
        &features(),
        &refs(&train_seqs),
        &refs(&val_seqs),
        &cfg.with_max_epochs(1),
    )
    .run()
    .expect("trains");
    assert_eq!(
        stopped
            .model
            .predict_sequence(&val_seqs[0])
            .expect("predicts"),
        one.model.predict_sequence(&val_seqs[0]).expect("predicts")
    );
}

#[test]
fn every_parameter_gets_a_gradient() {
    let device = Device::flex().autodiff();
    let mut rng = ModelRng::seed_from_u64(0);
    let tcn = TcnConfig::new(2)
        .with_target_half(2)
        .with_weight_norm(true)
        .init(&device, &mut rng)
        .expect("valid");
    let tf = TransformerConfig::new(2)
        .with_input_window(5)
        .with_d_model(8)
        .with_n_heads(2)
        .with_d_ff(8)
        .with_encoder_layers(1)
        .with_decoder_layers(1)
        .with_target_half(2)
        .init(&device, &mut rng)
        .expect("valid");
    let x = crate::init::uniform_tensor([2, 2, 12], 1.0, &mut rng, &device);
    let onehot = Tensor::<4>::ones([2, 12, 5, 3], &device);
    fn tensors<M: Module>(m: &M) -> usize {
        struct Count(usize);
        impl burn::module::ModuleVisitor for Count {
            fn visit_float<const D: usize>(&mut self, _: &burn::module::Param<Tensor<D>>) {
                self.0 += 1;
            }
        }
        let mut c = Count(0);
        m.visit(&mut c);
        c.0
    }
    let loss = target_window_loss(
        tcn.forward_tail(x.clone(), 0, Some(&mut rng)),
        onehot.clone(),
        1,
    );
    assert_eq!(
        GradientsParams::from_grads(loss.backward(), &tcn).len(),
        tensors(&tcn)
    );
    let loss = target_window_loss(tf.forward_tail(x, 0, Some(&mut rng)), onehot, 1);
    assert_eq!(
        GradientsParams::from_grads(loss.backward(), &tf).len(),
        tensors(&tf)
    );
}

#[test]
fn the_transformer_trains_through_the_same_loop() {
    let (train_seqs, val_seqs) = toy_data();
    let arch = Architecture::Transformer(small_transformer());
    let cfg = TrainConfig::transformer()
        .with_batch_size(2)
        .with_lr(3e-3)
        .with_max_epochs(3)
        .with_max_steps_per_epoch(Some(8));
    let out = Training::new(
        &arch,
        &features(),
        &refs(&train_seqs[..2]),
        &refs(&val_seqs),
        &cfg,
    )
    .run()
    .expect("trains");
    let log = &out.log;
    assert_eq!(log.epochs.len(), 3);
    assert!(
        log.epochs
            .iter()
            .all(|e| (1..=8).contains(&e.steps) && e.train_loss.is_finite())
    );
    assert!(log.epochs[2].train_loss < log.epochs[0].train_loss);
    let probs = out.model.predict_sequence(&val_seqs[0]).expect("predicts");
    assert_eq!(probs.len(), 300 * 11 * 3);
}

#[test]
fn bad_inputs_are_refused() {
    let (train_seqs, _) = toy_data();
    let t = refs(&train_seqs);
    let one = vec!["left_thigh_angle".to_string()];
    assert!(
        Training::new(&small_tcn(), &one, &t, &[], &quick())
            .run()
            .is_err()
    );
    assert!(
        Training::new(&small_tcn(), &features(), &[], &[], &quick())
            .run()
            .is_err()
    );
    assert!(
        Training::new(&small_tcn(), &features(), &t, &[], &quick().with_lr(0.0))
            .run()
            .is_err()
    );
    let (fit_part, val_part) = split_validation("toy", &t, 1, 0).expect("two users");
    assert_eq!(fit_part.len() + val_part.len(), 4);
    assert!(val_part.iter().all(|s| s.user == val_part[0].user));
    assert!(fit_part.iter().all(|s| s.user != val_part[0].user));
    assert!(split_validation("toy", &t, 2, 0).is_err());
}
