# A few-minute version of paper-self-labelling on the synthetic data: two new users, one
# ordering each, all three arms, three days; δ fixed at the paper's −10 so that it runs on its
# own (the paper version takes δ from the target-window experiment). Never a reported result.
name: quick-self-labelling
description: >-
  Quick synthetic check of the self-labelling days protocol (ground truth, self-label,
  thresholded self-label); small epochs.
dataset:
  path: data/synthetic
  features: [left_thigh_angle, right_thigh_angle]
window:
  target-half: 60
seeds: [0]
models:
  tcn:
    arch: tcn
    epochs: 6                 # 2 epochs stayed at chance; each day retrains from scratch
    min-epochs: 4
    patience: 3
protocol:
  self-labelling-days:
    days: 3
    sequences-per-day: 2
    orderings: 1
    new-users: [u01, u02]
    arms: [ground-truth, self-label, thresholded]
    threshold: 0.9
    delta: -10
    update: retrain
store-predictions:
  offsets: [-10, 0]
  sequences: first
