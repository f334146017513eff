# A few-minute version of paper-target-window on the synthetic data: AUROC per offset over
# −N..+N and the repeat baselines, predictions kept at −10 and 0. Never a reported result.
name: quick-target-window
description: >-
  Quick synthetic check of the target-window study (AUROC per offset, δ); small epochs.
dataset:
  path: data/synthetic
  features: [left_thigh_angle, right_thigh_angle]
window:
  target-half: 60
folds: leave-one-user-out
seeds: [0]
models:
  tcn:
    arch: tcn
    epochs: 8                 # enough for the TCN to learn here (2 epochs stayed at chance)
    min-epochs: 4
    patience: 3
    validation: { share: 0.2 }
  transformer:
    arch: transformer
    d-model: 16
    heads: 2
    encoder-layers: 1
    decoder-layers: 1
    feedforward: 32
    epochs: 1
    max-steps-per-epoch: 40   # the Transformer encodes one window per step: cap the work
  rf:
    arch: random-forest
    trees: 20
protocol: cross-validation
store-predictions:
  offsets: [-10, 0]
  sequences: first
# Stated in the spec, with no declaration (`gaitcast experiment claims` calls it exploratory):
# tested one-sided in this direction over the users both models
# scored, Holm-adjusted over this list; any other pair on the report is exploratory.
compare:
  - { model: tcn, against: rf, alternative: greater }
  - { model: transformer, against: rf, alternative: greater }
