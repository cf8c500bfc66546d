#!/usr/bin/env bash
# The machine's state in one minute: the clock (dependent vmulpd, latency 3 cycles), the FP
# units, the divider, a 2 MB pointer chase and stream; each alone, then two copies at once
# (what two independent jobs get). Run it beside `drumcal bench` to tell a slow machine from a
# slow engine. Needs gcc. Usage: bench/probes/run.sh
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
bin=${TMPDIR:-/tmp}/drumcal-probe
gcc -O2 -mavx2 "$here/probe.c" -o "$bin"
ghz=$("$bin" lat-mul 100000000 | awk '{print 3 * $4}')
echo "clock: ${ghz} GHz (vmulpd latency 3 cycles)"
# One probe's figure: cycles per operation, ns per load or GB/s.
figure() { awk -v g="$ghz" '/^chase/ {printf "%s ns per load ", $6; next}
  /^stream/ {printf "%s GB/s ", $6; next} {printf "%.1f cycles per op ", g / $4}'; }
for p in "tput-mul 200000000" "lat-sqrt 20000000" "tput-sqrt 20000000" "lat-div 20000000" \
  "tput-div 20000000" "chase 2048 20000000" "stream 2048 2000"; do
  # shellcheck disable=SC2086
  echo "${p%% *}: alone $("$bin" $p | figure); two at once $( ("$bin" $p & "$bin" $p; wait) | figure)"
done
