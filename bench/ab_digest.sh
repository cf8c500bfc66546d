#!/bin/bash
# Paired A/B timing of two engine_digest binaries (old and new engine), alternated so that both
# see the same machine: the shared VM's speed drifts by up to a third within minutes.
#
#   cp target/release/examples/engine_digest /tmp/digest_old   # before the change
#   ... change, cargo build --release --example engine_digest ...
#   bench/ab_digest.sh /tmp/digest_old target/release/examples/engine_digest [STEPS] [REPS] [THREADS]
#
# Prints the median throughput of each and the median (min, max) of the paired ratios B/A.
# Every run also prints its digest: the two must agree for a change meant to keep the results.
set -euo pipefail
A=$1; B=$2; S=${3:-1500}; R=${4:-10}; T=${5:-1}
rate() { "$1" "$S" --threads "$T" | tee -a /dev/stderr | sed 's/.*(\([0-9.e+]*\) particle.*/\1/'; }
for _ in $(seq "$R"); do
  echo "$(rate "$A") $(rate "$B")"
done | python3 "$(dirname "$0")/paired_ratio.py"
