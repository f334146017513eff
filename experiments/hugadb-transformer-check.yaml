# Before/after of the Transformer's two designs on one real leave-one-user-out fold: the
# per-window design (the default for specs that name no design) against the banded
# design, with the TCN beside them, on the fold that holds out p01 (trained on the other 14
# users), seed 0.
#
# - Same recipe for every model: AdamW lr 1e-3 (weight decay 1e-2), 20 % of every training
#   user's sequences held out for the validation loss, the quickstart TCN's augmentation, and
#   exactly 3 epochs (min-epochs = epochs = 3: every epoch runs and the third is kept), so the
#   designs see the data the same number of times. Three, because the per-window design costs
#   9-17 min per epoch on 2 shared cores; the TCN's own recipe (quick-hugadb.yaml: up to 20
#   epochs, early stopping) is not what is compared here.
# - Batch and crop are each design's defaults: per-window 8 crops x 64 steps, banded (and the
#   TCN) 32 x 512. That is what a spec naming only `design:` gets, which is the question (should
#   banded become the default?). It also means the per-window design takes 32 times as many
#   optimiser steps per epoch: if the banded design matches it anyway, that favours banded.
# - transformer-banded-1dec: the banded design with one decoder layer, its cheaper variant (the
#   banded design's default since this experiment; the others name their 2 layers).
# - transformer-banded-8x64, transformer-banded-1dec-8x64 and tcn-8x64: the banded design and the TCN at the per-window
#   design's 8 x 64, so that all three take the same optimiser steps (3 epochs at 32 x 512 are
#   about 37 steps: too few for any of the networks to learn much).
# - p01 is the first user in id order (taken by order, not by score).
# Query the result (AUROC at k is the macro AUROC at offset 0):
#   gaitcast query "SELECT model, \"offset\", value FROM run_metrics WHERE experiment = 'hugadb-transformer-check' AND metric = 'auroc' AND class = 'macro' AND \"offset\" IN (0, 10, 30, 60)"
name: hugadb-transformer-check
description: >-
  The Transformer's per-window and banded designs against each other and the TCN on the HuGaDB
  fold that holds out p01, same recipe, 3 epochs each, seed 0.
dataset:
  path: data/hugadb-v1
  features: [left_thigh_angle, right_thigh_angle]
window:
  target-half: 60
  edge: full-window
folds: { leave-one-user-out-subset: { test-users: [p01] } }
seeds: [0]
models:
  transformer-per-window:
    arch: transformer
    design: per-window
    lr: 1.0e-3
    epochs: 3
    min-epochs: 3
    validation: { share: 0.2 }
    augment: { offset-deg: 5.0, gain: 0.1 }
  transformer-banded:
    arch: transformer
    design: banded
    decoder-layers: 2
    lr: 1.0e-3
    epochs: 3
    min-epochs: 3
    validation: { share: 0.2 }
    augment: { offset-deg: 5.0, gain: 0.1 }
  transformer-banded-1dec:
    arch: transformer
    design: banded
    decoder-layers: 1
    lr: 1.0e-3
    epochs: 3
    min-epochs: 3
    validation: { share: 0.2 }
    augment: { offset-deg: 5.0, gain: 0.1 }
  # The same recipe at the per-window design's shape (8 x 64): the same number of optimiser
  # steps as transformer-per-window, so the designs differ in nothing else.
  transformer-banded-8x64:
    arch: transformer
    design: banded
    decoder-layers: 2
    batch: 8
    crop: 64
    lr: 1.0e-3
    epochs: 3
    min-epochs: 3
    validation: { share: 0.2 }
    augment: { offset-deg: 5.0, gain: 0.1 }
  # The matched pair that fits a short run on the shared cores: the per-window design's 3 epochs
  # above take hours there (about 400 steps an epoch, each encoding 512 windows of 57 samples),
  # so both designs also run exactly 120 optimiser steps at 8 x 64 (a third of an epoch, the
  # same crops in the same order: same seed), without a validation split, and are scored on
  # p01 like the others. An early-training comparison, not a trained model's AUROC.
  transformer-per-window-120:
    arch: transformer
    design: per-window
    lr: 1.0e-3
    epochs: 1
    min-epochs: 1
    max-steps-per-epoch: 120
    validation: none
    augment: { offset-deg: 5.0, gain: 0.1 }
  transformer-banded-120:
    arch: transformer
    design: banded
    decoder-layers: 2
    batch: 8
    crop: 64
    lr: 1.0e-3
    epochs: 1
    min-epochs: 1
    max-steps-per-epoch: 120
    validation: none
    augment: { offset-deg: 5.0, gain: 0.1 }
  transformer-banded-1dec-8x64:
    arch: transformer
    design: banded
    decoder-layers: 1
    batch: 8
    crop: 64
    lr: 1.0e-3
    epochs: 3
    min-epochs: 3
    validation: { share: 0.2 }
    augment: { offset-deg: 5.0, gain: 0.1 }
  tcn-8x64:
    arch: tcn
    batch: 8
    crop: 64
    channels: [16, 32, 64]
    kernel: 5
    dilations: [1, 2, 4]
    dropout: 0.1
    lr: 1.0e-3
    epochs: 3
    min-epochs: 3
    validation: { share: 0.2 }
    augment: { offset-deg: 5.0, gain: 0.1 }
  tcn:
    arch: tcn
    channels: [16, 32, 64]
    kernel: 5
    dilations: [1, 2, 4]
    dropout: 0.1
    lr: 1.0e-3
    epochs: 3
    min-epochs: 3
    validation: { share: 0.2 }
    augment: { offset-deg: 5.0, gain: 0.1 }
protocol: cross-validation
store-predictions:
  offsets: [-10, 0]
  sequences: first
