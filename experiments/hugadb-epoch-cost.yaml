# What one training epoch costs per architecture on a real leave-one-user-out fold: the TCN
# and the Transformer at their default batch and crop shapes, one epoch each on the 14 users
# other than p01, no validation split. Read the seconds per epoch from the registry:
#   gaitcast query "SELECT model, seconds FROM run_train_log WHERE experiment = 'hugadb-epoch-cost'"
# About 10 minutes on 2 cores (the Transformer's epoch and its evaluation dominate).
name: hugadb-epoch-cost
description: >-
  One training epoch of the TCN and of the Transformer on the HuGaDB fold that holds out p01.
dataset:
  path: data/hugadb-v1
  features: [left_thigh_angle, right_thigh_angle]
window:
  target-half: 60
  edge: full-window
folds: { explicit: { train: [p02, p03, p04, p05, p06, p07, p08, p09, p12, p13, p14, p15, p16, p18], test: [p01] } }
seeds: [0]
models:
  tcn:
    arch: tcn
    epochs: 1
    val-users: 0
  transformer:
    arch: transformer
    epochs: 1
    val-users: 0
protocol: cross-validation
store-predictions:
  offsets: [0]
  sequences: first
