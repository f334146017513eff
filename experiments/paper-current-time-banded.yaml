# Paper Sec. V-A with the Transformer of the banded design: `paper-current-time` with the same
# TCN and RF (the same 90 runs, shared by id) and its Transformer replaced by the banded design
# with one decoder layer, the design the fused training step runs. Everything
# else of the Transformer is paper-current-time's: d-model 32, 4 heads, 2 encoder layers,
# feed-forward 128, the 57-sample input window, lr 1e-3, up to 30 epochs.
#
# Why a separate experiment: the per-window Transformer that paper-current-time names costs
# about 150 h on a 2-core machine; the banded one is about 2.3x the TCN's epoch. On the one fold
# where both designs were trained (p01, 3 epochs, hugadb-transformer-check) banded was level or
# higher at k and +-10, lower at -60, +30 and +60, so per-window stays the default design and
# this experiment does not stand in for it. It answers: what AUROC does the Transformer reach
# over all 15 users when it is cheap enough to train on the paper's protocol?
#
# Runs are planned seed-major, so an interrupted run of this spec has all users of seed 0 first.
# Stated in the spec as in paper-current-time, with no declaration (exploratory), one-sided,
# Holm over this list.
name: paper-current-time-banded
description: >-
  Estimation at the current time: TCN vs Random Forest and the banded Transformer (one decoder
  layer), leave-one-user-out on HuGaDB v1 (paper Sec. V-A).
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
    dropout: 0.1
    lr: 1.0e-3
    epochs: 30
  transformer:
    arch: transformer
    design: banded
    d-model: 32
    heads: 4
    encoder-layers: 2
    decoder-layers: 1
    feedforward: 128
    input-window: 57
    lr: 1.0e-3
    epochs: 30
  rf:
    arch: random-forest
    trees: 100
    window: 60
    min-samples-leaf: 5
    features: [first, last, min, max, mean, std]
protocol: cross-validation
store-predictions:
  offsets: [-10, 0]
  sequences: all
compare:
  - { model: tcn, against: rf, alternative: greater }
  - { model: transformer, against: rf, alternative: greater }
