#!/bin/bash
# Alternated timing of several engine_digest binaries (for example variants of one change): each
# round runs every binary once, in the order given, so all see the same minutes of the shared
# VM. Prints, per binary, the median and the best throughput over the rounds. Use it to rank
# more than two builds; for two, bench/ab_digest.sh gives the paired ratios.
#
#   bench/ab_many.sh STEPS ROUNDS THREADS BIN...
#   bench/ab_many.sh 3000 8 1 /tmp/digest_old target/release/examples/engine_digest
set -euo pipefail
S=$1; R=$2; T=$3; shift 3
for _ in $(seq "$R"); do
  for b in "$@"; do
    echo "$b $("$b" "$S" --threads "$T" | sed 's/.*(\([0-9.e+]*\) particle.*/\1/')"
  done
done | python3 -c '
import collections, statistics, sys
runs = collections.defaultdict(list)
for line in sys.stdin:
    name, rate = line.split()
    runs[name].append(float(rate))
for name, r in runs.items():
    print("%s: median %.3e  best %.3e  over %d runs" % (name, statistics.median(r), max(r), len(r)))
'
