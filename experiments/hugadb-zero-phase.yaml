# The zero-phase twin of hugadb-current-time, a reference: everything is that experiment except
# the dataset, `data/hugadb-v1-zero-phase`, imported with `gaitcast data import hugadb
# ../shared/datasets/hugadb-v1 --processing zero-phase --out data/hugadb-v1-zero-phase`. There
# the resampler's centred kernel reads up to 0.33 s of the future (21 % of its weight more than
# 33 ms ahead), which no suit can; the default import is causal. Same labels, users, recipe and
# source rate (58.8 Hz): the difference is what looking ahead buys. One seed (0), compared per
# user with seed 0 of hugadb-current-time (the same seed draws the same validation sequences and
# initial weights). Its comparison is exploratory, as hugadb-current-time's.
name: hugadb-zero-phase
description: >-
  Zero-phase reference twin of hugadb-current-time: the same TCN vs Random Forest,
  leave-one-user-out, seed 0, on HuGaDB v1 imported with centred (look-ahead) filters.
dataset:
  path: data/hugadb-v1-zero-phase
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
    min-epochs: 6
    patience: 4
    validation: { share: 0.2 }
    augment: { offset-deg: 5.0, gain: 0.1 }
protocol: cross-validation
store-predictions:
  offsets: [-10, 0]
  sequences: first
# Tested one-sided in this direction over the users both models scored; exploratory (never
# declared).
compare:
  - { model: tcn, against: rf, alternative: greater }
