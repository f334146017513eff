# Algorithm 1's retraining beside hugadb-self-labelling's fine-tune: the same protocol (day
# groups, δ from the day-0 model's validation, arms, recipe, declared tests), except that every
# later day trains from scratch on the other users plus the new user's groups so far
# (`update: retrain`). On the first six new users in id order (p01, p03, p04, p05, p06, p07)
# and the first two orderings (0 = groups (0, 1, 2), 1 = (0, 2, 1)), fixed in this file before
# any run. Its day-0 models are hugadb-self-labelling's (same training, shared by key).
#
# Declared with it, before its runs: the paired per-user difference fine-tune − retrain of the
# day-2 AUROC per arm (each user's two orderings averaged first), its Hodges–Lehmann estimate
# and exact 95 % interval, against an equivalence margin of ±0.02 AUROC: the fine-tune lever is
# faithful on these users when that interval lies inside the margin. Computed by
# docs/self-labelling.md's query over both experiments.
name: hugadb-self-labelling-retrain
description: >-
  hugadb-self-labelling with Algorithm 1's retrain instead of the fine-tune, on its first six
  new users and first two orderings: what the fine-tune lever changes.
dataset:
  path: data/hugadb-v1
  features: [left_thigh_angle, right_thigh_angle]
window:
  target-half: 60
  edge: full-window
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
protocol:
  self-labelling-days:
    days: 3
    groups: stair-pairs
    orderings: 2
    new-users: [p01, p03, p04, p05, p06, p07]
    arms: [ground-truth, self-label]
    delta: day0-validation
    update: retrain
days-tests:
  alpha: 0.05
  improves:
    - { arm: ground-truth, from: 0, to: 2 }
    - { arm: self-label, from: 0, to: 2 }
  versus:
    - { arm: self-label, against: ground-truth, days: [1, 2], margin: 0.01 }
store-predictions:
  offsets: [-10, 0]
  sequences: first
