#!/bin/bash
# Paired A/B timing of two drumcal binaries on `drumcal bench`, alternated so that both see the
# same machine (the shared VM's speed drifts by up to a third within minutes), the order swapped
# from pair to pair. Use it for the flighted case, which engine_digest (plain only) does not cover, and for before/after tables.
#
#   git checkout OLD -- src && cargo build --release && cp target/release/drumcal /tmp/drumcal_old
#   git checkout HEAD -- src && cargo build --release
#   bench/ab_bench.sh /tmp/drumcal_old target/release/drumcal [CASE] [THREADS] [REPS] [SECONDS]
#
# CASE plain|flighted (default plain), THREADS (1), REPS pairs (5), SECONDS per bench run (4).
# Prints the median throughput of each and the median (min, max) of the paired ratios B/A.
set -euo pipefail
A=$1; B=$2; C=${3:-plain}; T=${4:-1}; R=${5:-5}; S=${6:-4}
rate() {
  "$1" --threads "$T" bench --case "$C" --seconds "$S" --json 2>/dev/null |
    python3 -c "import json, sys; print(json.load(sys.stdin)['particle_steps_per_s'])"
}
# The order alternates (A B, then B A): on this VM the second run of a pair is often a few per
# cent slower, and alternating cancels that position effect in the median.
for k in $(seq "$R"); do
  if [ $((k % 2)) = 1 ]; then
    a=$(rate "$A"); b=$(rate "$B")
  else
    b=$(rate "$B"); a=$(rate "$A")
  fi
  echo "$a $b"
done | python3 "$(dirname "$0")/paired_ratio.py" "$C, $T thread(s)"
