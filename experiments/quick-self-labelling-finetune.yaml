# quick-self-labelling with update: fine-tune: day 0 is the same model (same run settings, so
# the same day-0 AUROC); days 1 and 2 continue from the previous day's weights and input
# normalisation for at most 2 epochs at a third of the training rate, instead of retraining
# from scratch. Compare the two with `experiment_days`. Never a reported result.
name: quick-self-labelling-finetune
description: >-
  Quick synthetic check of the self-labelling days protocol with fine-tuning from the previous
  day's model (ground truth, self-label, thresholded self-label); small epochs.
dataset:
  path: data/synthetic
  features: [left_thigh_angle, right_thigh_angle]
window:
  target-half: 60
seeds: [0]
models:
  tcn:
    arch: tcn
    epochs: 2
protocol:
  self-labelling-days:
    days: 3
    sequences-per-day: 2
    orderings: 1
    new-users: [u01, u02]
    arms: [ground-truth, self-label, thresholded]
    threshold: 0.9
    delta: -10
    update: fine-tune
    fine-tune-epochs: 2
    fine-tune-lr: 3.0e-4
store-predictions:
  offsets: [-10, 0]
  sequences: first
