#!/bin/sh
# Renders a calibration's report.html to a PNG with headless Chromium (Debian package
# `chromium`), to look at it as a browser shows it:
#
#     scripts/render_report.sh results/demo/report.html /tmp/report.png [WIDTH [HEIGHT]]
#
# The window is WIDTH x HEIGHT pixels (default 1280 x 7000: tall enough for the whole page of a
# few plot groups; a longer page is cut at the bottom, so raise HEIGHT). The page needs nothing
# outside itself, so the render makes no network request.
set -eu
if [ $# -lt 2 ]; then
    echo "usage: $0 REPORT.html OUT.png [WIDTH [HEIGHT]]" >&2
    exit 2
fi
report=$1
out=$2
width=${3:-1280}
height=${4:-7000}
if [ ! -f "$report" ]; then
    echo "$0: $report: no such file (a calibration writes results/NAME/report.html)" >&2
    exit 2
fi
browser=$(command -v chromium || command -v chromium-browser || command -v google-chrome || true)
if [ -z "$browser" ]; then
    echo "$0: no Chromium found: install it (Debian: apt-get install chromium)" >&2
    exit 2
fi
abs=$(cd "$(dirname "$report")" && pwd)/$(basename "$report")
profile=$(mktemp -d)
trap 'rm -rf "$profile"' EXIT
# --no-sandbox: Chromium refuses to run as root with its sandbox (containers, CI).
"$browser" --headless --no-sandbox --disable-gpu --hide-scrollbars \
    --user-data-dir="$profile" --no-first-run --disable-extensions \
    --window-size="$width,$height" --screenshot="$out" "file://$abs" 2>/dev/null
if [ ! -s "$out" ]; then
    echo "$0: Chromium wrote no screenshot to $out" >&2
    exit 1
fi
echo "$out: $width x $height"
