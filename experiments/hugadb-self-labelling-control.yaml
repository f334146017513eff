# The control beside hugadb-self-labelling, added after its results were seen (they are in
# docs/self-labelling.md): every later day fine-tunes the previous day's model exactly as that
# file does (3 epochs at lr 5e-4, last weights kept, on the other users plus the day groups
# so far) but the new user's groups are added without any label, so a day trains on the other
# users alone. What a day gains here is what the extra epochs give without the new user's
# data; the main file's gains beyond it are the new user's. Same users, orderings, day groups
# and recipe; its day-0 models are hugadb-self-labelling's (shared by key). Exploratory: no
# test of it was declared before the main results.
name: hugadb-self-labelling-control
description: >-
  hugadb-self-labelling's control arm: the same fine-tunes with none of the new user's data
  labelled (exploratory, added after the main results).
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
    arms: [unlabelled]
    delta: day0-validation
    update: fine-tune
    fine-tune-epochs: 3
    fine-tune-lr: 5.0e-4
    fine-tune-keep: last
store-predictions:
  offsets: [-10, 0]
  sequences: first
