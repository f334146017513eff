# A documented subset of hugadb-self-labelling that fits a session on 2 cores: the first four new
# users of that file's list (p01, p03, p04, p05) and its first ordering (ordering 0), all three
# arms: 12 runs of three trainings each. Chosen by position in the list before any result, not by
# score. Its runs are the same computations as the full experiment's (a run id hashes the
# resolved config, not the experiment or its list of users), so running the full file later
# recomputes none of them. Everything below the name is hugadb-self-labelling's.
#
# Paper Sec. V-C on the real HuGaDB v1 recordings: a new user wears the suit over three days.
# Every HuGaDB user with at least six sequences is the new user in turn (14 of the 15: p02 has
# four); day 0 trains on the other users, tests on two of the new user's sequences; each later
# day adds the previous day's two sequences — with their true labels (ground-truth), labelled
# by the previous day's model at δ (self-label), or only where that model is at least 90 %
# confident (thresholded) — and tests on two new ones. Six orderings per user.
#
# The TCN's recipe is the headline one (hugadb-current-time): validation on 20 % of every
# training user's sequences — here of the *other* users only, drawn once and the same on every
# day — at least 6 and at most 20 epochs, patience 4. δ is hugadb-current-time's best mean
# offset (run it first). Algorithm 1's retrain: every day trains from scratch on D ∪ S.
#
# 14 users × 6 orderings × 3 arms = 252 runs of three trainings each: about a day on 2 cores.
# The day plot's means and 95 % intervals are over users (each user's orderings averaged
# first), the orderings drawn as dots.
name: hugadb-self-labelling-first
description: >-
  Subset (4 users, ordering 0) of hugadb-self-labelling. User-tailored self-labelling over three simulated days on HuGaDB v1: ground truth vs
  self-label vs thresholded self-label at δ from hugadb-current-time, every user with six or
  more sequences, six orderings (paper Sec. V-C, Algorithm 1).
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
    sequences-per-day: 2
    orderings: 1
    new-users: [p01, p03, p04, p05]
    arms: [ground-truth, self-label, thresholded]
    threshold: 0.9
    delta: { from-experiment: hugadb-current-time }
    update: retrain
store-predictions:
  offsets: [-10, 0]
  sequences: first
