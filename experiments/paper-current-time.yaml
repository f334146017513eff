# Paper Sec. V-A: estimation at the current time k.
# Leave-one-user-out over HuGaDB v1; the TCN's estimate at offset 0 against the Random Forest
# baseline (which only estimates the current step) and the Transformer. Reported: AUROC per
# user, the aggregated confusion matrices, and the paired Wilcoxon test TCN vs RF.
name: paper-current-time
description: >-
  Estimation at the current time: TCN vs Random Forest and Transformer, leave-one-user-out
  on HuGaDB v1 (paper Sec. V-A).
dataset:
  path: data/hugadb-v1
  features: [left_thigh_angle, right_thigh_angle]
window:
  target-half: 60          # N: 2 s back and 2 s ahead at 30 Hz
  edge: full-window
folds: leave-one-user-out
seeds: [0, 1, 2]
models:
  tcn:
    arch: tcn
    channels: [16, 32, 64]
    kernel: 5
    dilations: [1, 2, 4]   # receptive field 1 + 2·4·7 = 57 samples, about 2 s
    dropout: 0.1
    lr: 1.0e-3
    epochs: 30
  transformer:
    arch: transformer
    d-model: 32
    heads: 4
    encoder-layers: 2
    decoder-layers: 2
    feedforward: 128
    input-window: 57       # the TCN's receptive field: the same input
    lr: 1.0e-3
    epochs: 30
  rf:
    arch: random-forest
    trees: 100
    window: 60
    min-samples-leaf: 5
    features: [first, last, min, max, mean, std]
protocol: cross-validation
# The same as the target-window experiment, so that both plan the very same runs (same ids):
# Sec. V-A and V-B analyse one set of leave-one-user-out models, trained once.
store-predictions:
  offsets: [-10, 0]
  sequences: all
# Stated in the spec, with no declaration (`gaitcast experiment claims` calls it exploratory):
# tested one-sided in this direction over the users both models
# scored, Holm-adjusted over this list; any other pair on the report is exploratory.
compare:
  - { model: tcn, against: rf, alternative: greater }
  - { model: transformer, against: rf, alternative: greater }
