#!/usr/bin/env bash
# Screenshots a report page with headless Chromium (when it is installed at /usr/bin/chromium) so
# that the plots and tables can be looked at. By default it renders the sample report
# (examples/sample_report.rs) to /tmp/gaitcast-sample/index.html first; given a page, it
# screenshots that one instead (e.g. the quickstart's real-data report,
# reports/quick-hugadb/index.html). Nothing is fetched from a network: the page must be
# self-contained (checked) and Chromium runs with its background networking switched off.
#
#   crates/gaitcast-report/tests/screenshot.sh [OUT.png] [WIDTHxHEIGHT] [PAGE.html]
#
# OUT.png defaults to /tmp/gaitcast-sample/screenshot.png, the window to 1400x3000 (a narrow
# phone-like check: 420x3000). Set GAITCAST_SAMPLE_DIR to render the sample elsewhere. Exits 0
# without a screenshot when Chromium is absent.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../../.." && pwd)"
dir="${GAITCAST_SAMPLE_DIR:-/tmp/gaitcast-sample}"
out="${1:-$dir/screenshot.png}"
size="${2:-1400x3000}"
page="${3:-}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/gaitcast-target}"

if [[ -z "$page" ]]; then
    # Without -p, so that features resolve as for the whole workspace (no second build of deps).
    (cd "$root" && cargo run --quiet --example sample_report -- "$dir")
    page="$dir/index.html"
fi
page="$(cd "$(dirname "$page")" && pwd)/$(basename "$page")"
test -s "$page"
if grep -Eq 'https?://' "$page"; then
    echo "error: $page references a network resource" >&2
    exit 1
fi

chromium=/usr/bin/chromium
if [[ ! -x "$chromium" ]]; then
    echo "no $chromium: rendered $page, no screenshot taken"
    exit 0
fi
profile="$(mktemp -d)"
trap 'rm -rf "$profile"' EXIT
mkdir -p "$(dirname "$out")"
"$chromium" --headless --no-sandbox --disable-gpu --disable-quic --no-first-run \
    --disable-background-networking --disable-component-update --disable-sync \
    --hide-scrollbars --user-data-dir="$profile" --screenshot="$out" \
    --window-size="${size/x/,}" "file://$page" 2>/dev/null
test -s "$out"
echo "$out"
