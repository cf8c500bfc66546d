"""Summary of paired A/B timings: reads lines "A B" (throughputs of the old and the new binary,
run one after the other) from stdin and prints the median of each and the median (min, max) of
the paired ratios B/A. Used by ab_digest.sh and ab_bench.sh; an optional argument is a label."""
import statistics as st
import sys

r = [tuple(map(float, line.split())) for line in sys.stdin if line.strip()]
a = [x for x, _ in r]
b = [y for _, y in r]
q = [y / x for x, y in r]
label = sys.argv[1] + ": " if len(sys.argv) > 1 else ""
print("%sA median %.3e  B median %.3e  paired B/A median %.3f (min %.3f, max %.3f) over %d pairs"
      % (label, st.median(a), st.median(b), st.median(q), min(q), max(q), len(q)))
