# Paper Sec. V-C: a new user wears the suit over three days.
# Each user is the new user in turn. Day 0: train on the other users, test on two of the new
# user's sequences; each later day adds the previous day's two sequences (with true labels, or
# labelled by the previous day's model at offset δ) and tests on two new ones. Six orderings
# of the new user's sequences per user, both arms: 30 runs per arm on the paper's 5 users.
name: paper-self-labelling
description: >-
  User-tailored self-supervised fine-tuning over three simulated days, ground truth vs
  self-labelling at δ from the target-window experiment (paper Sec. V-C, Algorithm 1).
dataset:
  path: data/hugadb-v1
  features: [left_thigh_angle, right_thigh_angle]
window:
  target-half: 60
seeds: [0]
models:
  tcn:
    arch: tcn
    channels: [16, 32, 64]
    kernel: 5
    dilations: [1, 2, 4]
    lr: 1.0e-3
    epochs: 30
protocol:
  self-labelling-days:
    days: 3
    sequences-per-day: 2
    orderings: 6
    arms: [ground-truth, self-label]
    # δ ← evaluate(m): the best offset of the TCN in paper-target-window (the paper: −10).
    delta: { from-experiment: paper-target-window }
    update: retrain        # Algorithm 1: m ← retrain(D ∪ S)
store-predictions:
  offsets: [-10, 0]
  sequences: first
