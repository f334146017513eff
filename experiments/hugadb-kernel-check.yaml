# Issue 14's check that the fused TCN training kernel leaves the results where burn's autodiff
# puts them: the headline TCN recipe (hugadb-current-time's, unchanged) trained twice on the
# HuGaDB fold that holds out p01, seed 0 -- once with the fused step (`tcn`, the default kernel:
# these are runs of hugadb-current-time, same ids) and once through burn's autodiff
# (`tcn-burn`, `train-kernel: burn`: runs of their own). Same seed, same crops, shuffles,
# augmentation and dropout masks; the two differ only by float rounding in the sums, which
# early stopping may amplify. The check: AUROC at k and across the target window within 0.005.
# p01 is the first user in id order, fixed before any result of this file was seen.
name: hugadb-kernel-check
description: >-
  The fused TCN training kernel against burn's autodiff: hugadb-current-time's TCN on the
  leave-one-user-out fold holding out p01, seed 0, trained with each kernel.
dataset:
  path: data/hugadb-v1
  features: [left_thigh_angle, right_thigh_angle]
window:
  target-half: 60
  edge: full-window
folds: { leave-one-user-out-subset: { test-users: [p01] } }
seeds: [0]
models:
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
  tcn-burn:
    arch: tcn
    train-kernel: burn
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
