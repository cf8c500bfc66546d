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
done | python3 -c "
import sys, statistics as st
r = [tuple(map(float, l.split())) for l in sys.stdin]
a = [x for x, _ in r]; b = [y for _, y in r]; q = [y / x for x, y in r]
print('A median %.3e  B median %.3e  paired B/A median %.3f (min %.3f, max %.3f) over %d pairs'
      % (st.median(a), st.median(b), st.median(q), min(q), max(q), len(q)))"
