# A short-budget version of paper-current-time on the real HuGaDB v1 data: the TCN with 6
# epochs (early stopping on one held-out training user) against the paper's Random Forest,
# leave-one-user-out, one seed. It fits in about a quarter of an hour on 2 cores; the paper
# version (30 epochs, 3 seeds, with the Transformer) takes hours here.
name: hugadb-current-time-short
description: >-
  Estimation at the current time on HuGaDB v1, short training budget: TCN vs Random Forest,
  leave-one-user-out, seed 0.
dataset:
  path: data/hugadb-v1
  features: [left_thigh_angle, right_thigh_angle]
window:
  target-half: 60
  edge: full-window
folds: leave-one-user-out
seeds: [0]
models:
  rf:
    arch: random-forest
    trees: 100
    window: 60
    min-samples-leaf: 5
  tcn:
    arch: tcn
    channels: [16, 32, 64]
    kernel: 5
    dilations: [1, 2, 4]
    dropout: 0.1
    lr: 1.0e-3
    epochs: 6
    patience: 2
    val-users: 1
    augment: { offset-deg: 5.0, gain: 0.1 }
protocol: cross-validation
store-predictions:
  offsets: [-10, 0]
  sequences: first
# Stated in the spec, with no declaration (`gaitcast experiment claims` calls it exploratory):
# tested one-sided in this direction over the users both models
# scored (Holm over this list); any other pair on the report is exploratory.
compare:
  - { model: tcn, against: rf, alternative: greater }
