# quick-sweep.yaml with successive halving: per fold, the 16 variants train 1 epoch, the best 8
# by validation loss (20 % of the training users' sequences) go on to 2, the best 4 to 4, the
# best 2 to their 8 epochs; the others are recorded `stopped`. docs/performance.md compares the
# two. Run each in its own registry: the runs halving keeps are quick-sweep's own runs (same
# ids), so a registry that holds one's runs answers the other.
name: quick-sweep-halving
description: >-
  16 TCN variants (lr x dropout) on the four quick HuGaDB folds with successive halving
  (rungs at 1, 2 and 4 epochs, eta 2).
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
  # Rungs at 1, 2 and 4 epochs: 16 -> 8 -> 4 -> 2 variants per fold, the last 2 trained to 8.
  halving: { min-epochs: 1, eta: 2 }
protocol: cross-validation
store-predictions:
  offsets: [0]
  sequences: first
