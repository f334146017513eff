#!/usr/bin/env python3
"""Recompute a self-labelling experiment's figures from the registry with numpy/scipy,
independently of gaitcast's statistics: per arm and day the mean AUROC over new users (each
user's orderings averaged first) with its 95 % Student-t interval, the declared tests
(day 2 > day 0 per arm, one-sided exact Wilcoxon, Holm over the arms; self-label − ground-truth
on days 1 and 2, two-sided, with the Hodges–Lehmann estimate of the paired difference and its
exact 95 % interval), how many users each arm helped, the pseudo-labels' accuracy per day
(walking-labelled samples) and the share of labelled samples without a walking label, δ per
user, and the run times.

Usage: python3 bench/self_labelling.py EXPERIMENT [OTHER_EXPERIMENT] (run from the checkout,
with `gaitcast` on PATH or GAITCAST set to the binary; bench/headline.py beside it). With OTHER_EXPERIMENT (for instance
hugadb-self-labelling-retrain) it also gives the paired per-user difference EXPERIMENT − OTHER of
day 2 per arm on the users and orderings both ran, with its Hodges–Lehmann interval.
"""

import sys
from collections import defaultdict

import numpy as np
from scipy import stats

# The registry's SQL through `gaitcast query`, as bench/headline.py reads it.
from headline import query


def hodges_lehmann(d, level=0.95):
    """R's wilcox.test(d, conf.int=TRUE, exact=TRUE): median of the Walsh averages and the
    exact interval from the signed-rank null distribution."""
    d = np.asarray(d, dtype=float)
    n = len(d)
    walsh = np.sort([(d[i] + d[j]) / 2 for i in range(n) for j in range(i, n)])
    # exact null pmf of T+ for n untied ranks
    pmf = np.array([1.0])
    for k in range(1, n + 1):
        nxt = np.zeros(len(pmf) + k)
        nxt[: len(pmf)] += pmf / 2
        nxt[k:] += pmf / 2
        pmf = nxt
    cdf = np.cumsum(pmf)
    alpha = 1 - level
    q = int(np.argmax(cdf >= alpha / 2 * (1 - 64 * np.finfo(float).eps)))
    q = max(q, 1)
    m = len(walsh)
    achieved = 1 - 2 * float(pmf[:q].sum())
    return float(np.median(walsh)), float(walsh[q - 1]), float(walsh[m - q]), achieved


def holm(p):
    order = np.argsort(p)
    adj = np.empty(len(p))
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (len(p) - rank) * p[i]))
        adj[i] = running
    return adj


def user_means(exp):
    rows = query(
        f"""SELECT arm, "day", "user", ordering, auroc FROM experiment_days
            WHERE experiment = '{exp}' AND status = 'done' AND auroc IS NOT NULL
            ORDER BY ALL"""
    )
    cells = defaultdict(lambda: defaultdict(dict))
    for r in rows:
        cells[(r["arm"], int(r["day"]))][r["user"]][int(r["ordering"])] = float(r["auroc"])
    return cells


def main():
    exp = sys.argv[1]
    cells = user_means(exp)
    means = {k: {u: float(np.mean(list(o.values()))) for u, o in v.items()} for k, v in cells.items()}
    arms = sorted({a for a, _ in means})
    days = sorted({d for _, d in means})
    print(f"{exp}: mean AUROC over new users (orderings averaged first) [95 % t-interval]")
    for arm in arms:
        line = []
        for day in days:
            v = np.array(list(means.get((arm, day), {}).values()))
            if len(v) == 0:
                line.append("—")
                continue
            lo, hi = stats.t.interval(0.95, len(v) - 1, loc=v.mean(), scale=stats.sem(v)) if len(v) > 1 else (np.nan, np.nan)
            runs = sum(len(o) for o in cells[(arm, day)].values())
            line.append(f"day {day} {v.mean():.3f} [{lo:.3f}, {hi:.3f}] (n = {len(v)}, {runs} runs)")
        print(f"  {arm:<20} " + "; ".join(line))
    last = days[-1]
    print(f"declared: day {last} > day 0 per arm (one-sided exact Wilcoxon over users, Holm)")
    ps, lines = [], []
    for arm in arms:
        a, b = means.get((arm, last), {}), means.get((arm, 0), {})
        users = sorted(set(a) & set(b))
        d = np.array([a[u] - b[u] for u in users])
        if len(d) == 0:
            continue
        r = stats.wilcoxon(d, alternative="greater", method="exact")
        est, lo, hi, _ = hodges_lehmann(d)
        ps.append(r.pvalue)
        lines.append((arm, len(d), int((d > 0).sum()), r.statistic, r.pvalue, est, lo, hi))
    for (arm, n, up, w, p, est, lo, hi), ph in zip(lines, holm(np.array(ps)) if ps else []):
        print(f"  {arm:<20} helped {up} of {n}; W+ = {w:.0f}, p = {p:.4g}, Holm {ph:.4g}; HL {est:+.4f} [{lo:+.4f}, {hi:+.4f}]")
    if "self-label" in arms and "ground-truth" in arms:
        print("declared: self-label − ground-truth per day (two-sided exact Wilcoxon, HL 95 %, margin ±0.01)")
        for day in days[1:]:
            a, b = means.get(("self-label", day), {}), means.get(("ground-truth", day), {})
            users = sorted(set(a) & set(b))
            d = np.array([a[u] - b[u] for u in users])
            if len(d) == 0:
                continue
            r = stats.wilcoxon(d, alternative="two-sided", method="exact") if np.any(d != 0) else None
            est, lo, hi, level = hodges_lehmann(d)
            if level < 0.95 - 1e-12:
                verdict = "differs" if r and r.pvalue < 0.05 else f"not tested: {len(d)} users are too few for a 95 % interval"
            elif -0.01 < lo and hi < 0.01:
                verdict = "equivalent"
            else:
                verdict = "differs" if r and r.pvalue < 0.05 else "neither"
            print(f"  day {day}: n = {len(d)}, mean {d.mean():+.4f}, HL {est:+.4f} [{lo:+.4f}, {hi:+.4f}], p = {r.pvalue if r else 1:.4g}: {verdict}")
    labels = query(
        f"""SELECT p.arm, p."day", p."user", p.truth, p.label, sum(p.count) AS n
            FROM experiment_runs e JOIN pseudo_labels p USING (run_id) JOIN runs r USING (run_id)
            WHERE e.experiment = '{exp}' AND r.status = 'done' GROUP BY ALL ORDER BY ALL"""
    )
    acc = defaultdict(lambda: defaultdict(lambda: [0, 0]))
    share = defaultdict(lambda: [0, 0])
    for r in labels:
        key = (r["arm"], int(r["day"]))
        n = int(float(r["n"]))
        if r["label"] != "none":
            share[key][1] += n
            if r["truth"] == "none":
                share[key][0] += n
            else:
                acc[key][r["user"]][1] += n
                acc[key][r["user"]][0] += n if r["truth"] == r["label"] else 0
    print("pseudo-labels: accuracy on walking-labelled samples (mean over users [min, max]); labelled without a walking label")
    for key in sorted(acc):
        v = np.array([a / t for a, t in acc[key].values() if t > 0])
        s = share[key]
        print(f"  {key[0]:<20} day {key[1]}: {v.mean():.3f} [{v.min():.3f}, {v.max():.3f}]; {s[0] / max(s[1], 1):.3f}")
    deltas = query(
        f"""SELECT "user", min(delta) AS lo, max(delta) AS hi FROM experiment_days
            WHERE experiment = '{exp}' AND delta IS NOT NULL GROUP BY ALL ORDER BY ALL"""
    )
    if deltas:
        print("δ per new user (day-0 validation): " + ", ".join(f"{r['user']} {r['lo']}" for r in deltas))
    times = query(
        f"""SELECT count(*) AS runs, sum(r.wall_s) AS wall, median(r.wall_s) AS med
            FROM experiment_runs e JOIN runs r USING (run_id) WHERE e.experiment = '{exp}' AND r.status = 'done'"""
    )
    if times:
        t = times[0]
        print(f"runs done: {t['runs']}, run time {float(t['wall'] or 0):.0f} s (median {float(t['med'] or 0):.1f} s a run)")
    # Timestamp arithmetic needs DuckDB's ICU extension, which the registry does not load:
    # the span is computed here from the first start and the last end.
    span = query(
        f"""SELECT min(r.started_at) AS first, max(r.finished_at) AS last
            FROM experiment_runs e JOIN runs r USING (run_id) WHERE e.experiment = '{exp}' AND r.status = 'done'"""
    )
    if span and span[0]["first"]:
        from datetime import datetime

        t0, t1 = (datetime.fromisoformat(span[0][k].replace("Z", "+00:00")) for k in ("first", "last"))
        print(f"wall time from the first run's start to the last run's end: {(t1 - t0).total_seconds() / 60:.1f} min ({span[0]['first']} → {span[0]['last']})")
    per_user = query(
        f"""SELECT r."user", sum(r.wall_s) AS run_time
            FROM experiment_runs e JOIN runs r USING (run_id) WHERE e.experiment = '{exp}' AND r.status = 'done'
            GROUP BY ALL ORDER BY ALL"""
    )
    if per_user:
        rt = np.array([float(r["run_time"]) for r in per_user])
        print(f"run time per new user (its runs' seconds summed, shared trainings counted once where trained): median {np.median(rt):.0f} s, range {rt.min():.0f}–{rt.max():.0f} s over {len(rt)} users")
    if len(sys.argv) > 2:
        other = sys.argv[2]
        ocells = user_means(other)
        print(f"{exp} − {other}, day {last}, per user over the orderings both ran (HL 95 %)")
        for arm in arms:
            a, b = cells.get((arm, last), {}), ocells.get((arm, last), {})
            d = []
            for u in sorted(set(a) & set(b)):
                common = sorted(set(a[u]) & set(b[u]))
                if common:
                    d.append(np.mean([a[u][o] for o in common]) - np.mean([b[u][o] for o in common]))
            if d:
                est, lo, hi, level = hodges_lehmann(d)
                # The margin hugadb-self-labelling-retrain.yaml declares for this difference.
                inside = level >= 0.95 - 1e-12 and -0.02 < lo and hi < 0.02
                print(
                    f"  {arm:<20} n = {len(d)}, mean {np.mean(d):+.4f}, HL {est:+.4f} [{lo:+.4f}, {hi:+.4f}] "
                    f"(level {level:.3f}): {'inside' if inside else 'not inside'} ±0.02"
                )


if __name__ == "__main__":
    main()
