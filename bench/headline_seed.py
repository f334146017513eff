#!/usr/bin/env python3
"""One seed of an experiment recomputed with scipy from the registry: per-user macro AUROC at k of
the TCN and the RF, their means with the logit t-interval over users, the one-sided Wilcoxon
test tcn > rf with the Hodges-Lehmann estimate, the best past offset of the TCN curve and the
future offsets against both repeat baselines.

Usage (from the checkout): python3 bench/headline_seed.py EXPERIMENT SEED; GAITCAST names the
binary (default: gaitcast on PATH)."""
import csv
import io
import os
import subprocess
import sys

import numpy as np
from scipy import stats
from scipy.special import expit, logit

B = os.environ.get("GAITCAST", "gaitcast")
def q(sql):
    out=subprocess.run([B,"query",sql,"--format","csv"],check=True,capture_output=True,text=True).stdout
    return list(csv.DictReader(io.StringIO(out)))
exp=sys.argv[1]; seed=sys.argv[2]
rows=q(f"""SELECT model, "user", metric, "offset", value FROM experiment_metrics WHERE experiment='{exp}' AND class='macro' AND status='done' AND seed={seed} AND metric IN ('auroc','auroc_repeat')""")
d={}
for r in rows:
    if r['value'] in ('',None): continue
    d.setdefault((r['model'],r['metric'],int(r['offset'])),{})[r['user']]=float(r['value'])
def ci(v):
    z=logit(np.clip(v,1e-4,1-1e-4)); lo,hi=stats.t.interval(0.95,len(z)-1,loc=z.mean(),scale=stats.sem(z)); return expit(lo),expit(hi)
tcn=d[('tcn','auroc',0)]; rf=d[('rf','auroc',0)]
users=sorted(set(tcn)&set(rf))
a=np.array([tcn[u] for u in users]); b=np.array([rf[u] for u in users])
print("n",len(users))
print("tcn %.4f [%.4f, %.4f]"%(a.mean(),*ci(a)))
print("rf  %.4f [%.4f, %.4f]"%(b.mean(),*ci(b)))
w=stats.wilcoxon(a,b,alternative='greater'); print("wilcoxon W+=%s p=%.3g higher %d of %d"%(w.statistic,w.pvalue,(a>b).sum(),len(users)))
diffs=(a-b); walsh=[(diffs[i]+diffs[j])/2 for i in range(len(diffs)) for j in range(i,len(diffs))]; print("HL %.4f"%np.median(walsh))
# curve
curve={o:np.mean(list(v.values())) for (m,met,o),v in d.items() if m=='tcn' and met=='auroc'}
best=max((o for o in curve if o<=0), key=lambda o: curve[o]) if curve else None
print("delta (best past offset)",best, "%.4f"%curve[best] if best is not None else "")
for o in (10,30,60):
    if o in curve: print("tcn +%d %.4f"%(o,curve[o]), "repeat tcn %.4f"%np.mean(list(d[('tcn','auroc_repeat',o)].values())), "repeat rf %.4f"%np.mean(list(d[('rf','auroc_repeat',o)].values())))
