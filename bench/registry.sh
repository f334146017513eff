#!/usr/bin/env bash
# The registry at 1,000 and 10,000 runs: builds synthetic but valid registries
# (run folders written through the contract's writers by the `registry_bench` example, then
# `gaitcast registry rebuild`), and prints, for each size:
#   - open: `gaitcast query "SELECT 1"` (the whole process) and `Registry::open_read_only`
#     (in-process);
#   - an AUROC aggregate over `run_metrics` (the curve per model over 121 offsets) and a per-user
#     aggregate over `experiment_metrics`, in-process and through `gaitcast query`;
#   - `gaitcast registry rebuild`;
#   - the same AUROC curve from the running sums (`model_curves`), in-process and as a process;
#   - indexing one new run (`Registry::index_run`, what the runner does per run),
#     `gaitcast registry index` with nothing new (a stamp of `runs/`, no walk) and
#     `gaitcast registry index --full` (the walk over every folder);
# each as a ratio against DuckDB from Python over the same Parquet files (the same aggregate
# over `read_parquet` of every run's `metrics.parquet`; for the rebuild, the same kinds read into
# tables of a fresh file) where `import duckdb` works, and against the 1,000-run figure.
#
#   bench/registry.sh                 # SIZES="1000 10000" REPS=5 WORK=<fresh folder under /tmp>
#   SIZES="1000" REPS=3 bench/registry.sh
#   SKIP_BUILD=1 bench/registry.sh    # with the binaries already in $CARGO_TARGET_DIR
#   REUSE=1 WORK=/tmp/reg bench/registry.sh   # keep the run folders a previous run generated
#   REUSE=1 REBUILD=0 WORK=/tmp/reg bench/registry.sh   # and their catalogs (no rebuild figure)
#   BASELINE_BIN=/tmp/old bench/registry.sh   # also time another build's `gaitcast` and
#                                             # `registry_bench` (say, DuckDB at -O0) on the
#                                             # same catalogs, back to back
#
# The run folders are generated on every core (10,000 runs: 50,000 Parquet files, about 0.6 GB
# and a minute or two); the rebuild then makes the catalog they are timed on.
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
if [ "${SKIP_BUILD:-0}" != 1 ] && [ "$GAITCAST" != none ]; then
    cargo build --workspace --quiet
    cargo build --example registry_bench --quiet
fi
# GAITCAST=none: no CLI (the rebuild and the `query` process through the tool alone), for a
# build of the registry crate on its own, e.g. against another DuckDB library.
GAITCAST="${GAITCAST:-$CARGO_TARGET_DIR/debug/gaitcast}"
TOOL="${TOOL:-$CARGO_TARGET_DIR/debug/examples/registry_bench}"

BASELINE_BIN="${BASELINE_BIN:-}"
if [ -n "$BASELINE_BIN" ] && { ! [ -x "$BASELINE_BIN/gaitcast" ] || ! [ -x "$BASELINE_BIN/registry_bench" ]; }; then
    echo "BASELINE_BIN=$BASELINE_BIN needs gaitcast and registry_bench in it" >&2
    exit 2
fi

HAVE_PY_DUCKDB=0
if python3 -c "import duckdb" 2>/dev/null; then
    HAVE_PY_DUCKDB=1
    echo "baseline: DuckDB $(python3 -c 'import duckdb; print(duckdb.__version__)') from Python"
else
    echo "baseline: no duckdb module for Python (pip install duckdb); ratios against 1,000 runs only"
fi
echo "work folder: $WORK; load: $(cut -d' ' -f1-3 /proc/loadavg); $(nproc) cores"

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
    echo "== $N runs (load $(cut -d' ' -f1-3 /proc/loadavg)) =="
    # The runs `index-one` adds (bench<N>, bench<N+1>) are taken out again, so a reused folder
    # holds N runs.
    extra1="bench$(printf %06d "$N")"
    extra2="bench$(printf %06d "$((N + 1))")"
    have=$(find "$DIR/registry/runs" -mindepth 1 -maxdepth 1 -name 'bench*' ! -name "$extra1" ! -name "$extra2" 2>/dev/null | wc -l)
    if [ "${REUSE:-0}" = 1 ] && [ "$have" = "$N" ]; then
        rm -rf "${DIR:?}/registry/runs/$extra1" "${DIR:?}/registry/runs/$extra2"
        echo "  reusing the $N run folders under $DIR/registry/runs"
    else
        rm -rf "$DIR"
        mkdir -p "$DIR"
        "$TOOL" generate "$DIR/registry" --runs "$N" | sed 's/^/  /'
    fi
    du -sh "$DIR/registry/runs" | sed 's/^/  on disk: /'
    if [ "${REBUILD:-1}" = 0 ] && [ -f "$DIR/registry/gaitcast.duckdb" ] && [ "$GAITCAST" != none ]; then
        # The catalog of an earlier run kept: brought in step with the folders (the runs
        # `index-one` added are gone again) once `runs/` is older than the stamp's racy window.
        sleep 3
        (cd "$DIR" && "$GAITCAST" registry index | sed 's/^/  /')
        echo "  catalog kept (REBUILD=0): no rebuild figure"
    elif [ "$GAITCAST" != none ]; then
        start=$(date +%s.%N)
        (cd "$DIR" && "$GAITCAST" registry rebuild) | sed 's/^/  /'
        end=$(date +%s.%N)
        record "$N" rebuild_ms "$(python3 -c "print(f'{($end - $start) * 1e3:.1f}')")"
    else
        start=$(date +%s.%N)
        "$TOOL" rebuild "$DIR/registry" | sed 's/^/  /'
        end=$(date +%s.%N)
        record "$N" rebuild_ms "$(python3 -c "print(f'{($end - $start) * 1e3:.1f}')")"
    fi
    du -h "$DIR/registry/gaitcast.duckdb" | sed 's/^/  catalog: /'
    "$TOOL" time "$DIR/registry" --reps "$REPS" | while read -r name median _min rest; do
        record "$N" "${name}_ms" "$median"
    done
    AUROC_SQL="SELECT model, \"offset\", avg(value) AS auroc FROM run_metrics WHERE metric = 'auroc' AND class = 'macro' GROUP BY ALL ORDER BY model, \"offset\""
    CURVES_SQL="SELECT model, \"offset\", mean AS auroc FROM model_curves WHERE metric = 'auroc' AND class = 'macro' ORDER BY model, \"offset\""
    if [ "$GAITCAST" != none ]; then
        record "$N" cli_select_1_ms "$(cd "$DIR" && wall_ms "$GAITCAST" query "SELECT 1")"
        record "$N" cli_auroc_curve_ms "$(cd "$DIR" && wall_ms "$GAITCAST" query "$AUROC_SQL")"
        record "$N" cli_model_curves_ms "$(cd "$DIR" && wall_ms "$GAITCAST" query "$CURVES_SQL")"
    fi
    record "$N" tool_select_1_ms "$(wall_ms "$TOOL" query "$DIR/registry" "SELECT 1")"
    record "$N" tool_auroc_curve_ms "$(wall_ms "$TOOL" query "$DIR/registry" "$AUROC_SQL")"
    if [ "$HAVE_PY_DUCKDB" = 1 ]; then
        python_baseline "$DIR/registry" | while read -r name median _rest; do
            record "$N" "${name}_ms" "$median"
        done
    fi
    if [ -n "$BASELINE_BIN" ]; then
        # The other build on the same catalog, right after this one's figures.
        "$BASELINE_BIN/registry_bench" time "$DIR/registry" --reps "$REPS" | while read -r name median _min rest; do
            record "$N" "base_${name}_ms" "$median"
        done
        record "$N" base_cli_select_1_ms "$(cd "$DIR" && wall_ms "$BASELINE_BIN/gaitcast" query "SELECT 1")"
    fi
    "$TOOL" index-one "$DIR/registry" --index "$N" >"$WORK/index-one.txt"
    record "$N" index_run_ms "$(cut -d' ' -f2 "$WORK/index-one.txt")"
    record "$N" index_run_first_ms "$(cut -d' ' -f4 "$WORK/index-one.txt")"
    if [ "$GAITCAST" != none ]; then
        # The walk over every folder (what the first index after a change costs, and `--full`).
        record "$N" cli_registry_index_full_ms "$(cd "$DIR" && wall_ms "$GAITCAST" registry index --full)"
        # Nothing new since the last index: `runs/` unchanged for longer than the stamp's
        # 2-second racy window, and one index that stored its stamp.
        sleep 3
        (cd "$DIR" && "$GAITCAST" registry index >/dev/null)
        record "$N" cli_registry_index_ms "$(cd "$DIR" && wall_ms "$GAITCAST" registry index)"
    fi
    record "$N" index_new_ms "$("$TOOL" index-new "$DIR/registry" | cut -d' ' -f2)"
    echo "  load after: $(cut -d' ' -f1-3 /proc/loadavg)"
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
    ("registry_bench query \"SELECT 1\" (process, registry crate alone)", "tool_select_1_ms", None),
    ("Registry::open_read_only", "open_read_only_ms", None),
    ("SELECT 1 on an open registry", "select_1_ms", None),
    ("AUROC curve over run_metrics", "auroc_curve_run_metrics_ms", "py_auroc_curve_run_metrics_ms"),
    ("  the same through gaitcast query (process)", "cli_auroc_curve_ms", "py_auroc_curve_run_metrics_ms"),
    ("AUROC curve from the running sums (model_curves, in-process)", "auroc_curve_model_curves_ms", "py_auroc_curve_run_metrics_ms"),
    ("  the same through gaitcast query (process)", "cli_model_curves_ms", "py_auroc_curve_run_metrics_ms"),
    ("  the same through registry_bench query (process)", "tool_auroc_curve_ms", "py_auroc_curve_run_metrics_ms"),
    ("per-user AUROC over experiment_metrics", "per_user_experiment_metrics_ms", "py_per_user_experiment_metrics_ms"),
    ("registry rebuild (gaitcast registry rebuild; in-process with GAITCAST=none)", "rebuild_ms", "py_bulk_load_ms"),
    ("AUROC curve, gaitcast's catalog read by optimised DuckDB (Python)", "auroc_curve_run_metrics_ms", "pycat_auroc_curve_run_metrics_ms"),
    ("per-user AUROC, gaitcast's catalog read by optimised DuckDB (Python)", "per_user_experiment_metrics_ms", "pycat_per_user_experiment_metrics_ms"),
    ("index one new run (index_run, the next in a process)", "index_run_ms", None),
    ("  the first index_run of a process (reads the tables it touches)", "index_run_first_ms", None),
    ("gaitcast registry index, nothing new (process)", "cli_registry_index_ms", None),
    ("gaitcast registry index --full, the walk over every folder (process)", "cli_registry_index_full_ms", None),
    ("open for writing + index_new, nothing new (in-process)", "index_new_ms", None),
]
base_rows = [
    ("gaitcast query \"SELECT 1\" (process)", "cli_select_1_ms", "base_cli_select_1_ms"),
    ("Registry::open_read_only", "open_read_only_ms", "base_open_read_only_ms"),
    ("SELECT 1 on an open registry", "select_1_ms", "base_select_1_ms"),
    ("AUROC curve over run_metrics", "auroc_curve_run_metrics_ms", "base_auroc_curve_run_metrics_ms"),
    ("per-user AUROC over experiment_metrics", "per_user_experiment_metrics_ms", "base_per_user_experiment_metrics_ms"),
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
if any(n == m and k.startswith("base_") for (m, k) in fig for n in sizes):
    print()
    print("| figure | " + " | ".join(f"{n:,} runs: this build / baseline build = ratio" for n in sizes) + " |")
    print("|" + "---|" * (len(sizes) + 1))
    for label, key, base in base_rows:
        cells = []
        for n in sizes:
            a, b = fig.get((n, key)), fig.get((n, base))
            cells.append(f"{a:.1f} / {b:.1f} = {a / b:.2f}" if a and b else "-")
        print(f"| {label} | " + " | ".join(cells) + " |")
EOF
echo "raw figures: $RESULTS"
