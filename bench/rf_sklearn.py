#!/usr/bin/env python3
"""scikit-learn reference for gaitcast's Random Forest baseline.

Reads the CSVs that `cargo run -p gaitcast-models --example rf_compare -- --out DIR` writes
(DIR/train.csv, DIR/test.csv: feature columns then `label`, class index SA 0, LG 1, SD 2; and
DIR/rust_proba.csv, the Rust forest's probabilities on the test rows), fits
RandomForestClassifier(n_estimators=100, min_samples_leaf=5, random_state=0, n_jobs=2) and
prints fit time, predict time and the one-vs-rest macro AUROC (classes absent from the test
labels are left out, as the Rust side does). With rust_proba.csv it also scores the Rust
probabilities with scikit-learn's roc_auc_score and compares the two forests' predictions.

    python3 bench/rf_sklearn.py DIR [--trees 100] [--min-samples-leaf 5] [--jobs 2]
"""

import argparse
import os
import time

import numpy as np
from sklearn.ensemble import RandomForestClassifier
from sklearn.metrics import roc_auc_score

CLASSES = ["SA", "LG", "SD"]


def load(path):
    with open(path) as f:
        header = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, dtype=np.float64, ndmin=2)
    if header[-1] != "label":
        raise SystemExit(f"{path}: last column is {header[-1]!r}, expected 'label'")
    # The Rust side wrote f32 values in their shortest form; float32 recovers them exactly, and
    # scikit-learn's trees work in float32 anyway.
    return data[:, :-1].astype(np.float32), data[:, -1].astype(np.int64), header[:-1]


def ovr_macro_auroc(y, proba):
    per_class = {}
    for c in range(proba.shape[1]):
        pos = y == c
        if pos.any() and (~pos).any():
            per_class[CLASSES[c] if c < len(CLASSES) else str(c)] = roc_auc_score(pos, proba[:, c])
    return float(np.mean(list(per_class.values()))), per_class


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dir")
    ap.add_argument("--trees", type=int, default=100)
    ap.add_argument("--min-samples-leaf", type=int, default=5)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    x_train, y_train, names = load(os.path.join(args.dir, "train.csv"))
    x_test, y_test, _ = load(os.path.join(args.dir, "test.csv"))
    print(f"train {x_train.shape[0]} rows, test {x_test.shape[0]} rows, {x_train.shape[1]} features")

    rf = RandomForestClassifier(
        n_estimators=args.trees,
        min_samples_leaf=args.min_samples_leaf,
        random_state=args.seed,
        n_jobs=args.jobs,
    )
    t = time.perf_counter()
    rf.fit(x_train, y_train)
    fit_s = time.perf_counter() - t
    t = time.perf_counter()
    proba_sk = rf.predict_proba(x_test)
    predict_s = time.perf_counter() - t
    # predict_proba's columns follow rf.classes_; spread them onto all three classes.
    proba = np.zeros((x_test.shape[0], len(CLASSES)))
    proba[:, rf.classes_] = proba_sk
    auroc, per_class = ovr_macro_auroc(y_test, proba)
    nodes = np.mean([e.tree_.node_count for e in rf.estimators_])
    print(f"sklearn: fit {fit_s:.2f} s, predict {predict_s:.3f} s, mean nodes per tree {nodes:.0f}")
    print(f"sklearn: OvR macro AUROC {auroc:.4f}  " + "  ".join(f"{k} {v:.4f}" for k, v in per_class.items()))

    rust_path = os.path.join(args.dir, "rust_proba.csv")
    if os.path.exists(rust_path):
        rust = np.loadtxt(rust_path, delimiter=",", skiprows=1, ndmin=2)
        if rust.shape != proba.shape:
            raise SystemExit(f"{rust_path}: shape {rust.shape}, expected {proba.shape}")
        r_auroc, r_per_class = ovr_macro_auroc(y_test, rust)
        print(f"rust (scored by sklearn): OvR macro AUROC {r_auroc:.4f}  "
              + "  ".join(f"{k} {v:.4f}" for k, v in r_per_class.items()))
        agree = np.mean(rust.argmax(1) == proba.argmax(1))
        print(f"rust vs sklearn: argmax agreement {agree:.4f}, mean |p_rust - p_sklearn| "
              f"{np.abs(rust - proba).mean():.4f}, accuracy rust {np.mean(rust.argmax(1) == y_test):.4f} "
              f"sklearn {np.mean(proba.argmax(1) == y_test):.4f}")


if __name__ == "__main__":
    main()
