# A 16-variant TCN sweep over the quickstart's four HuGaDB folds (p01-p04): learning rate ×
# dropout, 8 epochs each (min-epochs 8: no early stopping, so every variant costs the same) and
# at most 60 optimiser steps per epoch. The baseline of quick-sweep-halving.yaml, which is this
# sweep with successive halving; docs/performance.md compares the two. Run each in its own
# registry: they plan the same run ids, and a registry that holds one's runs answers the other.
name: quick-sweep
description: >-
  16 TCN variants (lr x dropout) on the four quick HuGaDB folds, trained to their end; the
  baseline of successive halving.
dataset:
  path: data/hugadb-v1
  features: [left_thigh_angle, right_thigh_angle]
window:
  target-half: 60
  edge: full-window
folds: { leave-one-user-out-subset: { test-users: [p01, p02, p03, p04] } }
seeds: [0]
models:
  tcn:
    arch: tcn
    channels: [16, 32, 64]
    kernel: 5
    dilations: [1, 2, 4]
    dropout: 0.1
    lr: 1.0e-3
    epochs: 8
    min-epochs: 8
    patience: 4
    max-steps-per-epoch: 60
    validation: { share: 0.2 }
    augment: { offset-deg: 5.0, gain: 0.1 }
sweep:
  grid:
    tcn.lr: [3.0e-4, 1.0e-3, 3.0e-3, 1.0e-2]
    tcn.dropout: [0.0, 0.1, 0.2, 0.3]
protocol: cross-validation
store-predictions:
  offsets: [0]
  sequences: first
