#!/usr/bin/env bash
# The registry at 1,000 and 10,000 runs (issue 14): builds synthetic but valid registries
# (run folders written through the contract's writers by the `registry_bench` example, then
# `gaitcast registry rebuild`), and prints, for each size:
#   - open: `gaitcast query "SELECT 1"` (the whole process) and `Registry::open_read_only`
#     (in-process);
#   - an AUROC aggregate over `run_metrics` (the curve per model over 121 offsets) and a per-user
#     aggregate over `experiment_metrics`, in-process and through `gaitcast query`;
#   - `gaitcast registry rebuild`;
#   - indexing one new run (`Registry::index_run`, what the runner does per run) and
#     `gaitcast registry index` with nothing new (its walk over the folders);
# each as a ratio against DuckDB from Python over the same Parquet files (the same aggregate
# over `read_parquet` of every run's `metrics.parquet`; for the rebuild, the same kinds read into
# tables of a fresh file) where `import duckdb` works, and against the 1,000-run figure.
#
#   bench/registry.sh                 # SIZES="1000 10000" REPS=5 WORK=<fresh temp folder>
#   SIZES="1000" REPS=3 bench/registry.sh
#   SKIP_BUILD=1 bench/registry.sh    # with the binaries already in $CARGO_TARGET_DIR
#
# Nothing here asserts a time: it prints figures and ratios measured back to back in one run.
set -euo pipefail

cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/gaitcast-target}"
SIZES="${SIZES:-1000 10000}"
REPS="${REPS:-5}"
WORK="${WORK:-$(mktemp -d /tmp/gaitcast-registry-bench.XXXXXX)}"
mkdir -p "$WORK"

# SKIP_BUILD=1 uses the binaries already built (another build may hold cargo's lock).
if [ "${SKIP_BUILD:-0}" != 1 ]; then
    cargo build --workspace --quiet
    cargo build --example registry_bench --quiet
fi
GAITCAST="$CARGO_TARGET_DIR/debug/gaitcast"
TOOL="$CARGO_TARGET_DIR/debug/examples/registry_bench"

HAVE_PY_DUCKDB=0
if python3 -c "import duckdb" 2>/dev/null; then
    HAVE_PY_DUCKDB=1
    echo "baseline: DuckDB $(python3 -c 'import duckdb; print(duckdb.__version__)') from Python"
else
    echo "baseline: no duckdb module for Python (pip install duckdb); ratios against 1,000 runs only"
fi
echo "work folder: $WORK; load: $(cut -d' ' -f1-3 /proc/loadavg)"

# Median wall time in ms of a command run REPS times (in its own process each time).
wall_ms() {
    python3 - "$REPS" "$@" <<'EOF'
import subprocess, sys, time
reps, cmd = int(sys.argv[1]), sys.argv[2:]
samples = []
for _ in range(reps):
    start = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    samples.append((time.perf_counter() - start) * 1e3)
samples.sort()
print(f"{samples[len(samples) // 2]:.3f}")
EOF
}

# DuckDB from Python over the same files: the two aggregates (median ms, in-process) and the
# rebuild's equivalent (every ingested run kind read into tables of a fresh file).
python_baseline() {
    python3 - "$1" "$REPS" <<'EOF'
import duckdb, os, sys, tempfile, time
root, reps = sys.argv[1], int(sys.argv[2])
files = lambda kind: f"{root}/runs/[!.]*/{kind}.parquet"
queries = {
    "auroc_curve_run_metrics": f"""SELECT model, "offset", avg(value) AS auroc
        FROM read_parquet('{files("metrics")}') WHERE metric = 'auroc' AND class = 'macro'
        GROUP BY ALL ORDER BY model, "offset" """,
    "per_user_experiment_metrics": f"""SELECT "user", model, avg(value) AS auroc, count(*) AS n
        FROM read_parquet('{files("metrics")}') WHERE experiment = 'bench' AND metric = 'auroc'
        AND class = 'macro' AND "offset" = 0 GROUP BY ALL ORDER BY 1, 2""",
}
con = duckdb.connect()
con.execute("SET threads = 2")
for name, sql in queries.items():
    samples = []
    for _ in range(reps):
        start = time.perf_counter()
        rows = con.sql(sql).fetchall()
        samples.append((time.perf_counter() - start) * 1e3)
    samples.sort()
    print(f"py_{name} {samples[len(samples) // 2]:.3f} rows={len(rows)}")
# The same queries on gaitcast's own catalog (its tables and views), by this optimised DuckDB
# build: how much of gaitcast's time is its DuckDB compiled at -O0 (the dev profile).
catalog = duckdb.connect(f"{root}/gaitcast.duckdb", read_only=True)
catalog.execute("SET threads = 2")
for name, sql in {
    "auroc_curve_run_metrics": """SELECT model, "offset", avg(value) AS auroc FROM run_metrics
        WHERE metric = 'auroc' AND class = 'macro' GROUP BY ALL ORDER BY model, "offset" """,
    "per_user_experiment_metrics": """SELECT "user", model, avg(value) AS auroc, count(*) AS n
        FROM experiment_metrics WHERE experiment = 'bench' AND metric = 'auroc' AND class = 'macro'
        AND "offset" = 0 GROUP BY ALL ORDER BY 1, 2""",
}.items():
    samples = []
    for _ in range(reps):
        start = time.perf_counter()
        rows = catalog.sql(sql).fetchall()
        samples.append((time.perf_counter() - start) * 1e3)
    samples.sort()
    print(f"pycat_{name} {samples[len(samples) // 2]:.3f} rows={len(rows)}")
catalog.close()
with tempfile.TemporaryDirectory() as tmp:
    start = time.perf_counter()
    db = duckdb.connect(os.path.join(tmp, "b.duckdb"))
    db.execute("SET threads = 2")
    for kind in ["metrics", "confusion", "train_log", "fits"]:
        db.execute(f"CREATE TABLE {kind} AS SELECT * FROM read_parquet('{files(kind)}', union_by_name = true)")
    db.execute("CHECKPOINT")
    db.close()
    print(f"py_bulk_load {(time.perf_counter() - start) * 1e3:.3f}")
EOF
}

RESULTS="$WORK/results.txt"
: >"$RESULTS"
record() { echo "$1 $2 $3" | tee -a "$RESULTS"; }

for N in $SIZES; do
    DIR="$WORK/n$N"
    rm -rf "$DIR"
    mkdir -p "$DIR"
    echo "== $N runs =="
    "$TOOL" generate "$DIR/registry" --runs "$N" | sed 's/^/  /'
    du -sh "$DIR/registry/runs" | sed 's/^/  on disk: /'
    start=$(date +%s.%N)
    (cd "$DIR" && "$GAITCAST" registry rebuild) | sed 's/^/  /'
    end=$(date +%s.%N)
    record "$N" rebuild_ms "$(python3 -c "print(f'{($end - $start) * 1e3:.1f}')")"
    du -h "$DIR/registry/gaitcast.duckdb" | sed 's/^/  catalog: /'
    "$TOOL" time "$DIR/registry" --reps "$REPS" | while read -r name median _min rest; do
        record "$N" "${name}_ms" "$median"
    done
    record "$N" cli_select_1_ms "$(cd "$DIR" && wall_ms "$GAITCAST" query "SELECT 1")"
    record "$N" cli_auroc_curve_ms "$(cd "$DIR" && wall_ms "$GAITCAST" query \
        "SELECT model, \"offset\", avg(value) AS auroc FROM run_metrics WHERE metric = 'auroc' AND class = 'macro' GROUP BY ALL ORDER BY model, \"offset\"")"
    if [ "$HAVE_PY_DUCKDB" = 1 ]; then
        python_baseline "$DIR/registry" | while read -r name median _rest; do
            record "$N" "${name}_ms" "$median"
        done
    fi
    record "$N" index_run_ms "$("$TOOL" index-one "$DIR/registry" --index "$N" | cut -d' ' -f2)"
    record "$N" cli_registry_index_ms "$(cd "$DIR" && wall_ms "$GAITCAST" registry index)"
done

echo
echo "== figures (ms; ratios measured in this run) =="
python3 - "$RESULTS" $SIZES <<'EOF'
import sys
path, sizes = sys.argv[1], [int(s) for s in sys.argv[2:]]
fig = {}
for line in open(path):
    n, name, value = line.split()
    fig[(int(n), name)] = float(value)
rows = [
    ("gaitcast query \"SELECT 1\" (process)", "cli_select_1_ms", None),
    ("Registry::open_read_only", "open_read_only_ms", None),
    ("SELECT 1 on an open registry", "select_1_ms", None),
    ("AUROC curve over run_metrics", "auroc_curve_run_metrics_ms", "py_auroc_curve_run_metrics_ms"),
    ("  the same through gaitcast query (process)", "cli_auroc_curve_ms", "py_auroc_curve_run_metrics_ms"),
    ("per-user AUROC over experiment_metrics", "per_user_experiment_metrics_ms", "py_per_user_experiment_metrics_ms"),
    ("gaitcast registry rebuild", "rebuild_ms", "py_bulk_load_ms"),
    ("AUROC curve, gaitcast's catalog read by optimised DuckDB (Python)", "auroc_curve_run_metrics_ms", "pycat_auroc_curve_run_metrics_ms"),
    ("per-user AUROC, gaitcast's catalog read by optimised DuckDB (Python)", "per_user_experiment_metrics_ms", "pycat_per_user_experiment_metrics_ms"),
    ("index one new run (index_run)", "index_run_ms", None),
    ("gaitcast registry index, nothing new (process)", "cli_registry_index_ms", None),
]
first = sizes[0]
head = "| figure | " + " | ".join(f"{n:,} runs" for n in sizes)
if len(sizes) > 1:
    head += f" | {sizes[-1]:,} / {first:,}"
head += " | Python DuckDB, same files | gaitcast / Python |"
print(head)
print("|" + "---|" * (head.count("|") - 1))
for label, key, base in rows:
    cells = [f"{fig[(n, key)]:.1f}" if (n, key) in fig else "-" for n in sizes]
    line = f"| {label} | " + " | ".join(cells)
    if len(sizes) > 1:
        a, b = fig.get((first, key)), fig.get((sizes[-1], key))
        line += f" | {b / a:.2f}" if a and b else " | -"
    if base:
        per = [(fig.get((n, key)), fig.get((n, base))) for n in sizes]
        line += " | " + " / ".join(f"{p:.1f}" for _, p in per if p) + " | "
        line += " / ".join(f"{g / p:.2f}" for g, p in per if g and p) + " |"
    else:
        line += " | - | - |"
    print(line)
EOF
echo "raw figures: $RESULTS"
