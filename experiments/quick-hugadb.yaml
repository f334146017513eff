# The quickstart's real-data experiment: four folds of the headline HuGaDB experiment
# (hugadb-current-time, seed 0), so that a newcomer sees the paper's effects on the real
# recordings in about ten minutes on 2 cores instead of 88.
#
# - Which folds: the first four users in id order (p01, p02, p03, p04), taken by id
#   order, never chosen by score. Four, because `gaitcast quickstart` runs two
#   jobs: four TCNs are two rounds of about 3.5 min each here. Each fold trains on all 14 other
#   users, as in the full experiment.
# - The models are hugadb-current-time's TCN and Random Forest with identical settings, and the
#   folds have the same descriptors, so these 8 runs ARE runs of hugadb-current-time (same ids):
#   running the full experiment later recomputes none of them, and a registry that already holds
#   it answers this one at once.
# - What four users can show: the one-sided exact Wilcoxon test over n = 4 users has smallest
#   p = 1/16 = 0.0625, so the declared test below cannot reach p < 0.05 whatever the scores;
#   the full experiment (15 users) is the reported result. p03's gyroscope is amplified (rescaled
#   on import): the hardest user for both models.
# - The target window (AUROC per offset, δ, the repeat-the-current-estimate baselines) comes from
#   the same runs, as paper-target-window shares paper-current-time's runs.
name: quick-hugadb
description: >-
  Quickstart on the real HuGaDB v1 recordings: the headline TCN vs Random Forest on four
  leave-one-user-out folds (p01-p04, the first users in id order), seed 0.
dataset:
  path: data/hugadb-v1
  features: [left_thigh_angle, right_thigh_angle]
window:
  target-half: 60
  edge: full-window
folds: { leave-one-user-out-subset: { test-users: [p01, p02, p03, p04] } }
seeds: [0]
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
# Stated in the spec, with no declaration (`gaitcast experiment claims` calls it exploratory):
# tested one-sided in this direction over the users both models
# scored (Holm over this list); with 4 users it cannot be significant (see above).
compare:
  - { model: tcn, against: rf, alternative: greater }
