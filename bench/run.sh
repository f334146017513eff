#!/usr/bin/env bash
# gaitcast's TCN training step against the PyTorch reference (bench/pytorch_tcn.py), same shapes
# (batch 32 x (56 + 512) samples, 2 features, logits [32, 512, 121, 3]), both on 2 CPU threads,
# back to back; prints the ratio gaitcast / PyTorch per step (median and minimum over blocks of
# steps) and per epoch for both of gaitcast's TCN kernels (fused, the default, and burn's
# autodiff), the fused step's parts and GFLOP/s, and gaitcast's Transformer / TCN per step.
#
#   bench/run.sh [--steps 10] [--reps 3] [--tf-shape-steps 1] [--tch]
#
# --tf-shape-steps 0 skips the Transformer at the TCN's shape (about a minute and 12 GB per step).
# --tch also times the TCN step on LibTorch (burn's autodiff over libtorch's CPU device, the
# optional `tch` feature, built apart by bench/tch-env.sh's rules; OMP_NUM_THREADS=$THREADS) right
# after PyTorch and prints it against PyTorch and the fused kernel; it needs libtorch 2.9.0.
# Timing is only meaningful on a quiet machine: the script prints `uptime` before and after.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/gaitcast-target}"
THREADS="${THREADS:-2}"
STEPS=10 REPS=3 TF_STEPS=1 TCH=0
while [ $# -gt 0 ]; do
  case "$1" in
    --steps) STEPS="$2"; shift 2 ;;
    --reps) REPS="$2"; shift 2 ;;
    --tf-shape-steps) TF_STEPS="$2"; shift 2 ;;
    --tch) TCH=1; shift ;;
    *) echo "unknown argument $1" >&2; exit 2 ;;
  esac
done

# Build first, so that compiling is not timed (no -p: see ARCHITECTURE.md, build profiles).
cargo build --example bench --quiet
BENCH="$CARGO_TARGET_DIR/debug/examples/bench"
if [ "$TCH" = 1 ]; then
  # In a subshell: the LibTorch build's environment and target dir stay out of the others'.
  TCH_BENCH="$(
    source bench/tch-env.sh || { echo "--tch: $TCH_WHY" >&2; exit 1; }
    nice cargo build --workspace --features gaitcast-models/tch --example tch_bench --quiet >&2
    echo "$CARGO_TARGET_DIR/debug/examples/tch_bench"
  )"
  TCH_LIB_PATH="$(source bench/tch-env.sh && echo "$LD_LIBRARY_PATH")"
fi
TMP="$(mktemp -d)"
trap 'rm -rf "$TMP"' EXIT

field() { sed -E "s/.* $1=([^ ]+).*/\1/" <<<"$2"; }

echo "== load before: $(uptime)"
echo "== gaitcast (burn-flex, RAYON_NUM_THREADS=$THREADS)"
RAYON_NUM_THREADS="$THREADS" "$BENCH" --parts steps --steps "$STEPS" --reps "$REPS" \
  --tf-shape-steps "$TF_STEPS" >"$TMP/g" 2>&1
cat "$TMP/g"
G="$(grep '^RESULT gaitcast tcn ' "$TMP/g")"
B="$(grep '^RESULT gaitcast tcn-burn ' "$TMP/g")"
EPOCH_STEPS="$(field steps_per_epoch "$G")"

echo "== PyTorch (torch.set_num_threads($THREADS))"
python3 bench/pytorch_tcn.py --threads "$THREADS" --steps "$STEPS" --reps "$REPS" \
  --steps-per-epoch "$EPOCH_STEPS" >"$TMP/p" 2>&1
cat "$TMP/p"
P="$(grep '^RESULT pytorch ' "$TMP/p")"
if [ "$TCH" = 1 ]; then
  echo "== gaitcast on LibTorch (burn-tch, CPU, OMP_NUM_THREADS=$THREADS)"
  LD_LIBRARY_PATH="$TCH_LIB_PATH" OMP_NUM_THREADS="$THREADS" RAYON_NUM_THREADS="$THREADS" \
    "$TCH_BENCH" --backends libtorch --steps "$STEPS" --reps "$REPS" >"$TMP/t" 2>&1
  cat "$TMP/t"
  T="$(grep '^RESULT gaitcast tcn-libtorch ' "$TMP/t")"
fi
echo "== load after: $(uptime)"

python3 - "$(field step_s "$G")" "$(field step_min_s "$G")" "$(field epoch_s "$G")" \
  "$(field step_s "$B")" "$(field step_min_s "$B")" "$(field epoch_s "$B")" \
  "$(field step_s "$P")" "$(field step_min_s "$P")" "$(field epoch_s "$P")" "$EPOCH_STEPS" \
  "$(field gflop_per_step "$G")" <<'PY'
import sys
g, gmin, ge, b, bmin, be, p, pmin, pe, n, gflop = map(float, sys.argv[1:])
for name, x, xmin, xe in [("fused", g, gmin, ge), ("burn ", b, bmin, be)]:
    print(f"{name} per step (median): gaitcast {x*1e3:7.1f} ms  pytorch {p*1e3:7.1f} ms  gaitcast/pytorch {x/p:5.2f}")
    print(f"{name} per step (min)   : gaitcast {xmin*1e3:7.1f} ms  pytorch {pmin*1e3:7.1f} ms  gaitcast/pytorch {xmin/pmin:5.2f}")
    print(f"{name} per epoch        : gaitcast {xe:7.2f} s   pytorch {pe:7.2f} s   gaitcast/pytorch {xe/pe:5.2f}  ({int(n)} steps, no validation)")
print(f"fused / burn per step (median): {g/b:5.2f}; {gflop:.2f} GFLOP per step: fused {gflop/gmin:.1f} GFLOP/s, pytorch {gflop/pmin:.1f} GFLOP/s (at the min)")
PY
if [ "$TCH" = 1 ]; then
  python3 - "$(field step_s "$T")" "$(field step_min_s "$T")" "$(field epoch_s "$T")" \
    "$(field step_s "$G")" "$(field step_min_s "$G")" "$(field epoch_s "$G")" \
    "$(field step_s "$P")" "$(field step_min_s "$P")" "$(field epoch_s "$P")" <<'PY'
import sys
t, tmin, te, g, gmin, ge, p, pmin, pe = map(float, sys.argv[1:])
print(f"libtorch per step (median): {t*1e3:7.1f} ms  libtorch/pytorch {t/p:5.2f}  libtorch/fused {t/g:5.2f}")
print(f"libtorch per step (min)   : {tmin*1e3:7.1f} ms  libtorch/pytorch {tmin/pmin:5.2f}  libtorch/fused {tmin/gmin:5.2f}")
print(f"libtorch per epoch        : {te:7.2f} s   libtorch/pytorch {te/pe:5.2f}  libtorch/fused {te/ge:5.2f}")
PY
fi
