# The headline HuGaDB experiment: the TCN against the paper's Random Forest on the real HuGaDB v1
# recordings, leave-one-user-out over all 15 users, three seeds (per-user values are averaged
# over the seeds before any mean, interval or test; the seed spread is shown beside them).
#
# The data is the default import (`gaitcast data import hugadb ../shared/datasets/hugadb-v1`):
# the causal chain (every input sample from raw samples at or before its time, as a suit
# computes it) at the source rate of 58.8 Hz (upstream's average; the files carry no
# timestamps). Its zero-phase twin is hugadb-zero-phase.yaml, a reference.
#
# What was chosen after which result (history in docs/claims.md): the TCN's recipe was chosen
# after results on these users' test folds were seen (post hoc, so every comparison of it here
# is exploratory): a 6-epoch TCN lost to the RF on the leave-one-user-out test users (0.864 vs
# 0.881, p = 0.037); the recipe then became 20 epochs, and the validation share and the minimum
# epoch count below were added after those runs were seen. `compare: tcn > rf` was added after
# p = 0.015 was known, so no declaration covers it (`gaitcast report` calls it exploratory).
# The RF was never tuned; the gyroscope rescale (the import's default) was chosen on the RF's
# leave-one-user-out AUROC (0.881 vs 0.771 accelerometer-only). hugadb-selected.yaml chooses
# both models' recipes inside the training users instead. The recipe, and why each part makes
# early stopping represent the people a model will meet:
# - validation: 20 % of every training user's sequences (at least one each), drawn per user by
#   the seed, the validation loss averaged per user. One whole drawn user (the earlier
#   `val-users: 1`) let an unusual user (p03, amplified gyroscope) stop every fold at epoch 2.
# - min-epochs: 6 — no model is kept, and no training stops, before epoch 6 (the earlier runs
#   that stopped before epoch 6 had not learned).
# - at most 20 epochs, patience 4; angle offset ±5° and gain ±10 % augmentation.
# A model whose kept epoch did not learn (training loss ≥ 0.9 × the constant predictor's, or
# validation AUROC < 0.7) is flagged in the `fits` view and on the report.
# Measured on the zero-phase 60 Hz import: 88 min for all 90 runs on 2 cores
# (RAYON_NUM_THREADS=1 gaitcast run … --jobs 2).
name: hugadb-current-time
description: >-
  Estimation at the current time on HuGaDB v1: TCN (at most 20 epochs, early stopping on a
  share of every training user's sequences) vs Random Forest, leave-one-user-out, seeds 0–2.
dataset:
  path: data/hugadb-v1
  features: [left_thigh_angle, right_thigh_angle]
window:
  target-half: 60
  edge: full-window
folds: leave-one-user-out
seeds: [0, 1, 2]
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
# Tested one-sided in this direction over the users both models scored (Holm over this list);
# exploratory here (added after a result, never declared), any other pair on the report too.
compare:
  - { model: tcn, against: rf, alternative: greater }
