#!/usr/bin/env python3
"""Recompute the headline figures of an experiment from the registry with scipy, independently
of gaitcast's own statistics: per-user AUROC at offset 0 averaged over seeds, mean and 95 %
Student-t interval over users, the one-sided Wilcoxon signed-rank test the spec states (declared or not: `gaitcast experiment claims` says)
(model > against), the seed spread, the best TCN offset δ, and the fit check's flags.

Usage: python3 bench/headline.py EXPERIMENT [MODEL AGAINST] (run from the checkout, with
`gaitcast` on PATH or GAITCAST set to the binary).
"""

import csv
import io
import os
import subprocess
import sys

import numpy as np
from scipy import stats

GAITCAST = os.environ.get("GAITCAST", "gaitcast")


def query(sql):
    out = subprocess.run(
        [GAITCAST, "query", sql, "--format", "csv"], check=True, capture_output=True, text=True
    ).stdout
    return list(csv.DictReader(io.StringIO(out)))


def main():
    exp = sys.argv[1]
    model, against = (sys.argv[2], sys.argv[3]) if len(sys.argv) > 3 else ("tcn", "rf")
    rows = query(
        f"""SELECT model, "user", seed, avg(value) AS v FROM experiment_metrics
            WHERE experiment = '{exp}' AND metric = 'auroc' AND class = 'macro' AND "offset" = 0
            AND status = 'done' AND value IS NOT NULL GROUP BY ALL ORDER BY ALL"""
    )
    per = {}
    for r in rows:
        per.setdefault(r["model"], {}).setdefault(r["user"], {})[int(r["seed"])] = float(r["v"])
    users = sorted(set(per.get(model, {})) & set(per.get(against, {})))
    seeds = sorted({s for m in per.values() for u in m.values() for s in u})
    print(f"{exp}: {len(users)} users scored by both {model} and {against}; seeds {seeds}")
    print(f"| user | {model} | {against} | {model} per seed |")
    print("|---|---|---|---|")
    means = {model: [], against: []}
    for u in users:
        for m in (model, against):
            means[m].append(np.mean(list(per[m][u].values())))
        seeds_txt = " / ".join(f"{per[model][u][s]:.3f}" for s in sorted(per[model][u]))
        print(f"| {u} | {means[model][-1]:.3f} | {means[against][-1]:.3f} | {seeds_txt} |")
    for m in (model, against):
        x = np.array(means[m])
        lo, hi = stats.t.interval(0.95, len(x) - 1, loc=x.mean(), scale=stats.sem(x))
        print(f"{m}: mean {x.mean():.4f} [95 % t-interval {lo:.4f}, {hi:.4f}] over {len(x)} users")
    d = np.array(means[model]) - np.array(means[against])
    w = stats.wilcoxon(means[model], means[against], alternative="greater")
    print(
        f"Wilcoxon {model} > {against} (stated in the spec, one-sided): W+ = {w.statistic}, p = {w.pvalue:.4g};"
        f" {model} higher on {(d > 0).sum()} of {len(d)} users; Holm over the 1 stated comparison: same p"
    )
    for m in (model, against):
        spread = [
            np.mean([per[m][u][s] for u in users if s in per[m][u]])
            for s in seeds
            if any(s in per[m][u] for u in users)
        ]
        print(f"{m} mean over users per seed: " + ", ".join(f"{v:.4f}" for v in spread))
    curve = query(
        f"""SELECT "offset", avg(v) AS a FROM (SELECT "user", "offset", avg(value) AS v
            FROM experiment_metrics WHERE experiment = '{exp}' AND model = '{model}'
            AND metric = 'auroc' AND class = 'macro' AND status = 'done' AND value IS NOT NULL
            GROUP BY ALL) GROUP BY ALL ORDER BY 1"""
    )
    if curve:
        best = max(curve, key=lambda r: float(r["a"]))
        at = {int(r["offset"]): float(r["a"]) for r in curve}
        print(
            f"delta = {best['offset']} (mean AUROC {float(best['a']):.4f}); "
            + ", ".join(f"{o:+d}: {at[o]:.3f}" for o in (-60, -30, -10, 0, 10, 30, 60) if o in at)
        )
    flags = query(
        f"""SELECT model, fold, seed, reasons FROM experiment_fits WHERE experiment = '{exp}'
            AND NOT learned ORDER BY ALL"""
    )
    print(f"not learned: {len(flags)}")
    for f in flags:
        print(f"  {f['model']} {f['fold']} seed {f['seed']}: {f['reasons']}")
    fits = query(
        f"""SELECT model, count(*) AS n, avg(best_epoch) AS e, min(best_epoch) AS lo,
            max(best_epoch) AS hi FROM experiment_fits WHERE experiment = '{exp}'
            AND best_epoch IS NOT NULL GROUP BY ALL"""
    )
    for f in fits:
        print(f"{f['model']}: kept epoch mean {float(f['e']):.1f} (range {f['lo']}–{f['hi']}) over {f['n']} runs")
    wall = query(
        f"""SELECT model, count(*) AS n, sum(wall_s) AS s FROM runs JOIN experiment_runs
            USING (run_id) WHERE experiment_runs.experiment = '{exp}' GROUP BY ALL"""
    )
    for r in wall:
        print(f"{r['model']}: {r['n']} runs, {float(r['s']) / 60:.1f} min of run time in all")


if __name__ == "__main__":
    main()
