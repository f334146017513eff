# The TCN at a fuller budget on the real HuGaDB v1 data, against the paper's Random Forest:
# 20 epochs with early stopping (patience 4) on one held-out training user, angle offset/gain
# augmentation, leave-one-user-out, one seed. The Random Forest runs are the same computation as
# in hugadb-current-time-short and are shared with it (not recomputed). About 40 minutes on
# 2 cores; the paper version (30 epochs, 3 seeds, with the Transformer) takes hours here.
name: hugadb-current-time
description: >-
  Estimation at the current time on HuGaDB v1: TCN (20 epochs, early stopping) vs Random
  Forest, leave-one-user-out, seed 0.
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
    epochs: 20
    patience: 4
    val-users: 1
    augment: { offset-deg: 5.0, gain: 0.1 }
protocol: cross-validation
store-predictions:
  offsets: [-10, 0]
  sequences: first
# Declared before the results: tested one-sided in this direction over the users both models
# scored (Holm over this list); any other pair on the report is exploratory.
compare:
  - { model: tcn, against: rf, alternative: greater }
