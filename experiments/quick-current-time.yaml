# A few-minute version of paper-current-time on the synthetic paper-protocol data
# (`gaitcast data synth`, 5 users × 6 sequences): the same pipeline with tiny training
# budgets, for smoke tests and demos on 2 cores. Never a reported result.
name: quick-current-time
description: >-
  Quick synthetic check of the current-time comparison (TCN vs RF and Transformer,
  leave-one-user-out); small epochs.
dataset:
  path: data/synthetic
  features: [left_thigh_angle, right_thigh_angle]
window:
  target-half: 60
  edge: full-window
folds: leave-one-user-out
seeds: [0]
models:
  tcn:
    arch: tcn
    channels: [16, 32, 64]
    kernel: 5
    dilations: [1, 2, 4]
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
    input-window: 57
    epochs: 1
    max-steps-per-epoch: 40   # the Transformer encodes one window per step: cap the work
  rf:
    arch: random-forest
    trees: 20
    window: 60
    min-samples-leaf: 5
protocol: cross-validation
# The same as the target-window experiment, so that both plan the very same runs (same ids):
# Sec. V-A and V-B analyse one set of leave-one-user-out models, trained once.
store-predictions:
  offsets: [-10, 0]
  sequences: first
# Stated in the spec, with no declaration (`gaitcast experiment claims` calls it exploratory):
# tested one-sided in this direction over the users both models
# scored, Holm-adjusted over this list; any other pair on the report is exploratory.
compare:
  - { model: tcn, against: rf, alternative: greater }
  - { model: transformer, against: rf, alternative: greater }
