# The headline comparison with both models' recipes chosen inside the training users: for every
# outer fold (leave-one-user-out over the 15 users, seed 0), a grouped 3-fold cross-validation
# over that fold's 14 training users scores each candidate (macro AUROC at k, mean over the inner
# test users), and the best one is trained on all 14 and scored on the outer test user, who
# steers no choice (test crates/gaitcast-runner/tests/select.rs). The RF gets a search budget
# like the TCN's. Each fold's choice is in the registry (`SELECT * FROM selection`).
#
# Declared with `gaitcast experiment declare` before any of its runs (experiments/
# hugadb-selected.declared.jsonl). The direction tcn > rf was formed on earlier results of the
# same 15 users (docs/claims.md), so this is a declared test of a hypothesis those users
# suggested, not a confirmation on new people. The gyroscope rescale of the import stays the
# post-hoc choice it was (stated in docs/claims.md); the data is the default causal import at
# 58.8 Hz.
name: hugadb-selected
description: >-
  TCN vs Random Forest on HuGaDB v1 with each model's recipe selected by an inner grouped
  3-fold cross-validation over each outer fold's training users; leave-one-user-out, seed 0.
dataset:
  path: data/hugadb-v1
  features: [left_thigh_angle, right_thigh_angle]
window:
  target-half: 60
  edge: full-window
folds: leave-one-user-out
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
select:
  inner-folds: 3
  seed: 0
  candidates:
    # The headline's recipe, and a shorter training.
    tcn: [ {}, { epochs: 10, min-epochs: 4 } ]
    # The paper's forest, deeper and shallower leaves, and more trees with a depth limit.
    rf: [ {}, { min-samples-leaf: 1 }, { min-samples-leaf: 20 }, { trees: 200, max-depth: 12 } ]
protocol: cross-validation
store-predictions:
  offsets: [-10, 0]
  sequences: first
# Declared (see above): one-sided in this direction over the 15 users, Holm over this list.
compare:
  - { model: tcn, against: rf, alternative: greater }
