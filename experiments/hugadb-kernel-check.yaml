# The check that the fused training kernels leave the results where burn's autodiff
# puts them, on the HuGaDB fold that holds out p01, seed 0:
# - the headline TCN recipe (hugadb-current-time's, unchanged) trained twice -- once with the
#   fused step (`tcn`, the default kernel: these are runs of hugadb-current-time, same ids) and
#   once through burn's autodiff (`tcn-burn`, `train-kernel: burn`: runs of their own);
# - the banded Transformer (one decoder layer, batch 32 x 512, exactly 6 epochs) trained with
#   its fused step (`transformer-banded`, the default kernel) and through burn's autodiff
#   (`transformer-banded-burn`).
# Same seed, same crops, shuffles, augmentation and dropout masks; each pair differs only by
# float rounding in the sums, which early stopping may amplify. The check: AUROC at k and
# across the target window within 0.005.
# p01 is the first user in id order (taken by order, not by score).
name: hugadb-kernel-check
description: >-
  The fused training kernels against burn's autodiff: hugadb-current-time's TCN and the banded
  Transformer on the leave-one-user-out fold holding out p01, seed 0, trained with each kernel.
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
  transformer-banded:
    arch: transformer
    design: banded
    lr: 1.0e-3
    epochs: 6
    min-epochs: 6
    validation: { share: 0.2 }
    augment: { offset-deg: 5.0, gain: 0.1 }
  transformer-banded-burn:
    arch: transformer
    design: banded
    train-kernel: burn
    lr: 1.0e-3
    epochs: 6
    min-epochs: 6
    validation: { share: 0.2 }
    augment: { offset-deg: 5.0, gain: 0.1 }
protocol: cross-validation
store-predictions:
  offsets: [-10, 0]
  sequences: first
