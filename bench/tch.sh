#!/usr/bin/env bash
# gaitcast on LibTorch (cargo feature `gaitcast-models/tch`, off by default): builds with the
# feature in its own target dir (see bench/tch-env.sh) and runs crates/gaitcast-models/tests/tch.rs
# on libtorch's CPU device — forward equal to burn-flex's for the TCN and the Transformer, a TCN
# training on LibTorch that follows the same training on burn-flex, its model saved and loaded
# back on both. CI (.ci/run) runs it when libtorch 2.9.0 is there.
#
#   bench/tch.sh            build and test
#   bench/tch.sh --check    say whether libtorch is there (exit 1 and the reason when not)
#   bench/tch.sh --bench [--steps 10 --reps 3 --backends fused,burn,libtorch]
#                           also time the TCN step on each backend in one process (examples/tch_bench.rs)
#
# The build runs under `nice` (CARGO_BUILD_JOBS caps its jobs); the first one compiles the burn
# stack, tch and torch-sys' C++ wrapper against libtorch's headers.
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=bench/tch-env.sh
if ! source bench/tch-env.sh; then
    echo "$TCH_WHY"
    exit 1
fi
mode=test
if [[ "${1:-}" == --check ]]; then
    echo "libtorch $TCH_VERSION in $TCH_LIB"
    exit 0
elif [[ "${1:-}" == --bench ]]; then
    mode=bench
    shift
elif [[ $# -gt 0 ]]; then
    echo "unknown argument $1 (--check, --bench)" >&2
    exit 2
fi
FEATURES=(--workspace --features gaitcast-models/tch)
echo "tch: libtorch $TCH_VERSION from $TCH_LIB, target dir $CARGO_TARGET_DIR"
start=$(date +%s)
nice cargo test "${FEATURES[@]}" --test tch --no-run
echo "tch: test build $(( $(date +%s) - start )) s"
start=$(date +%s)
cargo test "${FEATURES[@]}" --test tch -- --nocapture
echo "tch: tests/tch.rs on LibTorch CPU ran in $(( $(date +%s) - start )) s"
if [[ $mode == bench ]]; then
    nice cargo build "${FEATURES[@]}" --example tch_bench
    THREADS="${THREADS:-2}"
    echo "== load before: $(uptime)"
    OMP_NUM_THREADS="$THREADS" RAYON_NUM_THREADS="$THREADS" \
        "$CARGO_TARGET_DIR/debug/examples/tch_bench" "$@"
    echo "== load after: $(uptime)"
fi
