# Paper Sec. V-B: estimation over the whole target window −N..+N.
# AUROC per offset for the TCN and the Transformer, and the repeat-the-estimate-at-k baselines
# of all three models; δ is the offset with the best mean AUROC (the paper finds δ = −10).
# Predictions at offsets −10 and 0 are kept for the plots and for the self-labelling study.
name: paper-target-window
description: >-
  Estimation in a time window: AUROC per target-window offset for TCN, Transformer and the
  RF repeat baseline, leave-one-user-out on HuGaDB v1 (paper Sec. V-B).
dataset:
  path: data/hugadb-v1
  features: [left_thigh_angle, right_thigh_angle]
window:
  target-half: 60
  edge: full-window
folds: leave-one-user-out
seeds: [0, 1, 2]
models:
  tcn:
    arch: tcn
    channels: [16, 32, 64]
    kernel: 5
    dilations: [1, 2, 4]
    lr: 1.0e-3
    epochs: 30
  transformer:
    arch: transformer
    d-model: 32
    heads: 4
    encoder-layers: 2
    decoder-layers: 2
    input-window: 57
    lr: 1.0e-3
    epochs: 30
  rf:
    arch: random-forest   # offset 0 only: the "repeat the estimate at k" baseline
    trees: 100
    window: 60
    min-samples-leaf: 5
protocol: cross-validation
store-predictions:
  offsets: [-10, 0]
  sequences: all
# Stated in the spec, with no declaration (`gaitcast experiment claims` calls it exploratory):
# tested one-sided in this direction over the users both models
# scored, Holm-adjusted over this list; any other pair on the report is exploratory.
compare:
  - { model: tcn, against: rf, alternative: greater }
  - { model: transformer, against: rf, alternative: greater }
