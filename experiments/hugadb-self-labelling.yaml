# Paper Sec. V-C (Algorithm 1) on the real HuGaDB v1 recordings: does self-labelling tailor the
# model to a new user? A new user wears the suit over three days; every HuGaDB user with three
# day groups is the new user in turn (14 of the 15; p02 has two and only trains the others'
# models).
#
# Day groups (`groups: stair-pairs`, written here before any result of this protocol): every
# sequence of the paper holds all three modes; a HuGaDB file holds level walking and one stair
# direction. A group pairs the user's i-th recording with stair ascent and its i-th recording
# with stair descent (each list in file-id order), kept when the pair holds level walking too;
# the first three such pairs are the user's groups, and the six orderings are their
# permutations (paper: 6 per user). Day 0 trains on the other users and tests on the
# ordering's first group; each later day adds the group tested the day before, with its true
# walking labels (ground-truth) or labelled by the previous day's model at δ (self-label: every
# sample the suit recorded that hindsight reaches, standing and turning included, since a suit
# cannot tell them apart), and tests on the next group.
#
# δ (`day0-validation`): chosen in every run by the day-0 model on its own validation
# sequences, a 20 % share of every *other* user's sequences: no model that chooses it has seen
# the new user.
#
# Update (`fine-tune`, keep: last): the paper's text fine-tunes the model on the new data
# (Sec. III-C) while Algorithm 1 retrains it. Every later day starts from the previous day's
# model and trains 3 epochs at lr 5e-4 on the other users plus the new user's groups so far,
# keeping the last weights (early stopping on the other users' validation would keep the
# starting weights whenever adapting to the new user costs the others a little). 3 epochs (not
# more) so that the protocol fits an afternoon on 2 cores. Chosen before any run of this file; `hugadb-self-labelling-retrain` runs Algorithm 1's retraining beside it
# on 6 users × 2 orderings.
#
# The TCN's recipe is the headline one (hugadb-current-time): validation on 20 % of every
# training user's sequences (here of the other users only, drawn once, the same every day), at
# least 6 and at most 20 epochs, patience 4.
#
# The declared tests (`days-tests`, below) were written in this file before any of its runs:
# per arm, day 2 > day 0 (one-sided exact Wilcoxon signed-rank over users, each user's six
# orderings averaged first, Holm over the two); self-label − ground-truth on days 1 and 2
# (two-sided, the Hodges–Lehmann estimate with its exact 95 % interval, equivalent when that
# interval lies inside ±0.01 AUROC).
name: hugadb-self-labelling
description: >-
  User-tailored self-labelling over three simulated days on HuGaDB v1 (paper Sec. V-C,
  Algorithm 1): ground truth vs self-label, day groups of one stair-ascent and one stair-descent
  recording, δ from the day-0 model's validation on the training users, each day fine-tuned
  from the day before; 14 new users × 6 orderings.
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
    arms: [ground-truth, self-label]
    delta: day0-validation
    update: fine-tune
    fine-tune-epochs: 3
    fine-tune-lr: 5.0e-4
    fine-tune-keep: last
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
