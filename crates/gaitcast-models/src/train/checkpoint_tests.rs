//! Tests of training checkpoints: a training interrupted after an epoch and started again ends
//! bit for bit as the uninterrupted one, for every stepper; a damaged checkpoint or another
//! training's is never used.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

use super::tests::{quick, refs, small_tcn};
use super::*;
use crate::testutil::features;
use crate::transformer::TransformerDesign;

/// The training tests' toy data: four training sequences of two users, one validation user.
fn data() -> (Vec<Sequence>, Vec<Sequence>) {
    super::tests::toy_data()
}

/// An epoch's log line without its seconds, floats as bits: (epoch, training loss, validation
/// loss, validation AUROC, steps, best).
type EpochBits = (usize, u64, Option<u64>, Option<u64>, usize, bool);

/// A training's outcome as the tests compare it: the log without its seconds, and the
/// probabilities of the validation sequence (bit for bit).
#[derive(Debug, PartialEq)]
struct Seen {
    epochs: Vec<EpochBits>,
    best_epoch: Option<usize>,
    stopped_early: bool,
    start: Option<StartEval>,
    probs: Vec<u32>,
}

fn seen(out: &TrainOutcome, val: &Sequence) -> Seen {
    Seen {
        epochs: out
            .log
            .epochs
            .iter()
            .map(|e| {
                (
                    e.epoch,
                    e.train_loss.to_bits(),
                    e.val_loss.map(f64::to_bits),
                    e.val_auroc0.map(f64::to_bits),
                    e.steps,
                    e.best,
                )
            })
            .collect(),
        best_epoch: out.log.best_epoch,
        stopped_early: out.log.stopped_early,
        start: out.log.start,
        probs: out
            .model
            .predict_sequence(val)
            .expect("predicts")
            .iter()
            .map(|p| p.to_bits())
            .collect(),
    }
}

/// One training (a fine-tune of `start` when given) with checkpoints in `dir`; `stop_after`:
/// the process "dies" (a panic) right after that epoch. Returns the outcome (`None` when it
/// died), the epochs it ran and what the checkpoints said.
fn attempt(
    arch: &Architecture,
    cfg: &TrainConfig,
    start: Option<&TrainedModel>,
    dir: &Path,
    stop_after: Option<usize>,
) -> (Option<TrainOutcome>, Vec<usize>, Vec<String>) {
    let (train_seqs, val_seqs) = data();
    let mut notices = Vec::new();
    let mut ran = Vec::new();
    let out = {
        let mut notice = |m: &str| notices.push(m.to_string());
        let mut ck = Checkpoints::new(dir, &mut notice);
        let mut progress = |e: &EpochLog| {
            ran.push(e.epoch);
            if Some(e.epoch) == stop_after {
                panic!("killed after epoch {}", e.epoch);
            }
        };
        let (fit, val) = (refs(&train_seqs), refs(&val_seqs));
        catch_unwind(AssertUnwindSafe(|| {
            Training::new(arch, &features(), &fit, &val, cfg)
                .from(start)
                .checkpoints(&mut ck)
                .progress(&mut progress)
                .run()
        }))
        .ok()
        .map(|r| r.expect("trains"))
    };
    (out, ran, notices)
}

/// The training (a fine-tune of `start` when given) without checkpoints.
fn uninterrupted(
    arch: &Architecture,
    cfg: &TrainConfig,
    start: Option<&TrainedModel>,
) -> TrainOutcome {
    let (train_seqs, val_seqs) = data();
    let (fit, val) = (refs(&train_seqs), refs(&val_seqs));
    Training::new(arch, &features(), &fit, &val, cfg)
        .from(start)
        .run()
        .expect("trains")
}

/// Trains without checkpoints, then with one interrupted after `stop_after` and started
/// again, then once more after it finished; asserts all three end identically.
fn resumes_bit_for_bit(
    arch: &Architecture,
    cfg: &TrainConfig,
    start: Option<&TrainedModel>,
    stop_after: usize,
) {
    let (_, val_seqs) = data();
    let reference = seen(&uninterrupted(arch, cfg, start), &val_seqs[0]);
    let epochs = reference.epochs.len();
    assert!(
        epochs > stop_after,
        "the reference ran {epochs} epochs, the test stops after {stop_after}"
    );
    let dir = tempfile::tempdir().expect("tempdir");
    let (died, ran, notices) = attempt(arch, cfg, start, dir.path(), Some(stop_after));
    assert!(died.is_none(), "the first attempt was to die");
    assert_eq!(ran, (1..=stop_after).collect::<Vec<_>>());
    assert!(notices.is_empty(), "{notices:?}");
    let files: Vec<_> = std::fs::read_dir(dir.path())
        .expect("reads")
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(files.len(), 1, "one checkpoint file: {files:?}");
    assert!(files[0].ends_with(".ckpt"), "{files:?}");

    let (out, ran, notices) = attempt(arch, cfg, start, dir.path(), None);
    let out = out.expect("the second attempt finishes");
    assert_eq!(ran, (stop_after + 1..=epochs).collect::<Vec<_>>());
    assert_eq!(
        notices,
        [format!(
            "continuing its training after epoch {stop_after} of {}, from its checkpoint",
            cfg.max_epochs
        )]
    );
    assert_eq!(seen(&out, &val_seqs[0]), reference);

    // A finished training's checkpoint hands its outcome back without an epoch.
    let (out, ran, notices) = attempt(arch, cfg, start, dir.path(), None);
    assert!(ran.is_empty(), "{ran:?}");
    assert_eq!(notices.len(), 1);
    assert!(
        notices[0].starts_with("its training had finished"),
        "{notices:?}"
    );
    assert_eq!(
        seen(&out.expect("finishes"), &val_seqs[0]),
        reference,
        "taken from the finished checkpoint"
    );
}

/// Dropout and augmentation on, so the generator's position matters.
fn noisy() -> TrainConfig {
    quick().with_max_epochs(4).with_augment(
        crate::batch::AugmentConfig::new()
            .with_angle_offset_deg(5.0)
            .with_gain(0.1),
    )
}

#[test]
fn a_fused_tcn_training_continues_from_its_checkpoint_bit_for_bit() {
    resumes_bit_for_bit(&small_tcn(), &noisy(), None, 2);
}

#[test]
fn a_burn_tcn_training_continues_from_its_checkpoint_bit_for_bit() {
    let cfg = noisy()
        .with_max_epochs(3)
        .with_kernel(Some(TrainKernel::Burn));
    resumes_bit_for_bit(&small_tcn(), &cfg, None, 1);
}

#[test]
fn a_banded_transformer_training_continues_from_its_checkpoint_bit_for_bit() {
    let arch = Architecture::Transformer(
        super::tests::small_transformer().with_design(Some(TransformerDesign::Banded)),
    );
    let cfg = TrainConfig::transformer()
        .with_batch_size(2)
        .with_lr(3e-3)
        .with_max_epochs(3)
        .with_patience(100)
        .with_max_steps_per_epoch(Some(6));
    resumes_bit_for_bit(&arch, &cfg, None, 1);
}

#[test]
fn a_fine_tune_continues_from_its_checkpoint_bit_for_bit() {
    let (train_seqs, _) = data();
    let start = Training::new(
        &small_tcn(),
        &features(),
        &refs(&train_seqs[..2]),
        &[],
        &quick().with_max_epochs(1),
    )
    .run()
    .expect("trains")
    .model;
    resumes_bit_for_bit(&small_tcn(), &noisy().with_max_epochs(3), Some(&start), 1);
}

#[test]
fn early_stopping_is_kept_across_an_interruption() {
    // Patience 1 at a learning rate that overshoots: the training stops early, and the
    // resumed one stops at the same epoch with the same best epoch.
    let cfg = noisy().with_max_epochs(12).with_patience(1).with_lr(0.3);
    let reference = uninterrupted(&small_tcn(), &cfg, None);
    assert!(
        reference.log.stopped_early,
        "the reference is to stop early: {:?}",
        reference.log
    );
    let last = reference.log.epochs.len();
    resumes_bit_for_bit(&small_tcn(), &cfg, None, last - 1);
}

#[test]
fn a_damaged_or_foreign_checkpoint_is_not_used() {
    let cfg = noisy().with_max_epochs(3);
    let arch = small_tcn();
    let dir = tempfile::tempdir().expect("tempdir");
    let (_, _, _) = attempt(&arch, &cfg, None, dir.path(), Some(1));
    let file = std::fs::read_dir(dir.path())
        .expect("reads")
        .flatten()
        .next()
        .expect("a checkpoint")
        .path();
    let mut bytes = std::fs::read(&file).expect("reads");
    let middle = bytes.len() / 2;
    bytes[middle] ^= 0x40;
    std::fs::write(&file, &bytes).expect("writes");
    let (out, ran, notices) = attempt(&arch, &cfg, None, dir.path(), None);
    assert_eq!(ran, vec![1, 2, 3], "trained from its first epoch");
    assert_eq!(notices.len(), 1, "{notices:?}");
    assert!(
        notices[0].contains(&file.display().to_string())
            && notices[0].contains("SHA-256 does not match")
            && notices[0].ends_with("training from its first epoch"),
        "{notices:?}"
    );
    let (_, val_seqs) = data();
    let reference = uninterrupted(&arch, &cfg, None);
    assert_eq!(
        seen(&out.expect("finishes"), &val_seqs[0]),
        seen(&reference, &val_seqs[0])
    );

    // Truncated: said, not used.
    std::fs::write(&file, &bytes[..bytes.len() / 3]).expect("writes");
    let (_, ran, notices) = attempt(&arch, &cfg, None, dir.path(), None);
    assert_eq!(ran, vec![1, 2, 3]);
    assert_eq!(notices.len(), 1, "{notices:?}");

    // Another seed is another training: its own file, never this one's.
    let before = std::fs::read(&file).expect("reads");
    let (_, ran, notices) = attempt(&arch, &cfg.clone().with_seed(7), None, dir.path(), None);
    assert_eq!(ran, vec![1, 2, 3]);
    assert!(notices.is_empty(), "{notices:?}");
    assert_eq!(std::fs::read_dir(dir.path()).expect("reads").count(), 2);
    assert_eq!(std::fs::read(&file).expect("reads"), before);
}

#[test]
fn an_unusable_checkpoint_folder_is_said_and_training_goes_on() {
    let cfg = quick().with_max_epochs(2);
    let dir = tempfile::tempdir().expect("tempdir");
    // A file where the folder should be: nothing can be written below it.
    let blocked = dir.path().join("blocked");
    std::fs::write(&blocked, b"not a folder").expect("writes");
    let (out, ran, notices) = attempt(&small_tcn(), &cfg, None, &blocked, None);
    assert!(out.is_some());
    assert_eq!(ran, vec![1, 2]);
    // Reading it fails (said), and the first write fails (said once, not at every epoch).
    assert_eq!(notices.len(), 2, "{notices:?}");
    assert!(
        notices[0].starts_with("cannot read the training checkpoint")
            && notices[0].ends_with("training from its first epoch"),
        "{notices:?}"
    );
    assert!(
        notices[1].starts_with("cannot write the training checkpoint")
            && notices[1].ends_with("training goes on without checkpoints"),
        "{notices:?}"
    );
}

/// Successive halving's rungs: paused after epoch 1, then after epoch 3, then run to the end;
/// each leg continues from the checkpoint and the last ends as the uninterrupted training.
#[test]
fn a_training_paused_at_rungs_ends_as_the_uninterrupted_one() {
    let cfg = noisy().with_max_epochs(5).with_patience(100);
    let arch = small_tcn();
    let (train_seqs, val_seqs) = data();
    let reference = seen(&uninterrupted(&arch, &cfg, None), &val_seqs[0]);
    assert_eq!(reference.epochs.len(), 5);
    let dir = tempfile::tempdir().expect("tempdir");
    let (fit, val) = (refs(&train_seqs), refs(&val_seqs));
    let leg = |pause: Option<usize>| {
        let mut notice = |_: &str| {};
        let mut ck = Checkpoints::new(dir.path(), &mut notice);
        let mut ran = Vec::new();
        let mut progress = |e: &EpochLog| ran.push(e.epoch);
        let out = Training::new(&arch, &features(), &fit, &val, &cfg)
            .checkpoints(&mut ck)
            .progress(&mut progress)
            .pause_after(pause)
            .run()
            .expect("trains");
        (out, ran)
    };
    let (first, ran) = leg(Some(1));
    assert_eq!(ran, [1]);
    assert!(first.log.paused && !first.log.stopped_early);
    // Its log so far is the reference's first epoch, bit for bit.
    assert_eq!(seen(&first, &val_seqs[0]).epochs[..], reference.epochs[..1]);
    let (second, ran) = leg(Some(3));
    assert_eq!(ran, [2, 3]);
    assert!(second.log.paused);
    assert_eq!(
        seen(&second, &val_seqs[0]).epochs[..],
        reference.epochs[..3]
    );
    // A pause at or past the end is no pause.
    let (last, ran) = leg(Some(9));
    assert_eq!(ran, [4, 5]);
    assert!(!last.log.paused);
    assert_eq!(seen(&last, &val_seqs[0]), reference);
}
