# The diagnostic arm beside hugadb-self-labelling: self-labels made exactly as that file's
# self-label arm makes them (the previous day's model at δ from the day-0 validation), but only
# on the samples the ground-truth arm trains on (those with a walking label), so that the
# quality of the labels and the choice of samples can be told apart. Same users, orderings,
# day groups, update and recipe; its day-0 models are hugadb-self-labelling's (shared by key).
# Optional: 126 fine-tunes beside the main protocol's.
#
# Declared with it, before its runs: self-label-walking − ground-truth on days 1 and 2
# (two-sided, Hodges–Lehmann with its exact 95 % interval, margin ±0.01), as the main file
# declares for the self-label arm.
name: hugadb-self-labelling-walking
description: >-
  hugadb-self-labelling's diagnostic arm: self-labels only on the walking-labelled samples the
  ground-truth arm trains on.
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
    orderings: 6
    arms: [self-label-walking]
    delta: day0-validation
    update: fine-tune
    fine-tune-epochs: 3
    fine-tune-lr: 5.0e-4
    fine-tune-keep: last
store-predictions:
  offsets: [-10, 0]
  sequences: first
