# shellcheck shell=bash
# Sourced by bench/tch.sh and bench/run.sh --tch: the environment of gaitcast's optional LibTorch
# backend (cargo feature `gaitcast-models/tch`, burn's deprecated burn-tch over tch 0.22, which
# wants libtorch 2.9.0). libtorch comes from the installed torch 2.9.0 wheel (the wheel ships
# `torch/lib` and `torch/include`; torch-sys finds them with LIBTORCH_USE_PYTORCH=1) or from
# `LIBTORCH=<dir>` when that is set. The binaries do not carry an rpath, so `lib/` goes on
# LD_LIBRARY_PATH. The build has its own target dir (GAITCAST_TCH_TARGET_DIR, default
# ~/.cache/gaitcast-tch): the feature changes the features of crates under burn-flex (tch's
# dependencies), so in the shared target dir it would add a second copy of the whole burn stack
# beside the default build's; apart, neither build ever waits on the other's lock.
#
# Sets TCH_LIB (libtorch's lib/) and TCH_WHY (why not, when it returns 1).
TCH_WHY=""
if [[ -n "${LIBTORCH:-}" ]]; then
    TCH_LIB="${LIBTORCH_LIB:-$LIBTORCH}/lib"
    version="$(cat "$LIBTORCH/build-version" 2>/dev/null || echo unknown)"
    unset LIBTORCH_USE_PYTORCH
else
    # The wheel's location and version (stderr dropped: torch warns when numpy is missing).
    info="$(python3 -c 'import os, torch; print(os.path.dirname(torch.__file__)); print(torch.__version__)' 2>/dev/null)" \
        || { TCH_WHY="no libtorch: python3 cannot import torch and LIBTORCH is not set"; return 1; }
    TCH_LIB="$(sed -n 1p <<<"$info")/lib"
    version="$(sed -n 2p <<<"$info")"
    export LIBTORCH_USE_PYTORCH=1
fi
if [[ ! -e "$TCH_LIB/libtorch_cpu.so" ]]; then
    TCH_WHY="no libtorch_cpu.so in $TCH_LIB"
    return 1
fi
# tch 0.22's own check (torch-sys' build script) refuses any other version at build time;
# saying so here turns a build failure into a skip. LIBTORCH_BYPASS_VERSION_CHECK skips both.
if [[ "${version%%+*}" != 2.9.0 && -z "${LIBTORCH_BYPASS_VERSION_CHECK:-}" ]]; then
    TCH_WHY="libtorch $version in $TCH_LIB; tch 0.22 (burn-tch 0.22.1) needs 2.9.0"
    return 1
fi
export LD_LIBRARY_PATH="$TCH_LIB${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
export CARGO_TARGET_DIR="${GAITCAST_TCH_TARGET_DIR:-$HOME/.cache/gaitcast-tch}"
TCH_VERSION="$version"
return 0
