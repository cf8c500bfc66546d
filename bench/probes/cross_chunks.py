#!/usr/bin/env python3
"""Per-chunk times of a 2-thread `plain` run, split by whether a chunk holds pairs across the
threads' ranges. Reads the PROBE lines that a build with `cross_chunks.diff` applied (on
dc8bae9) prints on stderr after `drumcal bench --threads 2`.

Pair stage: the first thread's chunks whose pairs reach the second thread's particles ("A
cross") against its other chunks. Gather stage: the second thread's chunks whose particles
have such pairs ("B cross") against its other chunks. "excess" is what the cross chunks cost
beyond the others' rate, us per step. Usage: cross_chunks.py RUN.txt...
"""
import sys


def load(path):
    rows = {}
    for line in open(path):
        if line.startswith("PROBE ") and not line.startswith("PROBE chunk"):
            k, pair_ns, _, gather_ns, _, cross = line.split()[1:]
            rows[int(k)] = (float(pair_ns), float(gather_ns), int(cross))
    return rows


def main():
    for path in sys.argv[1:]:
        rows = load(path)
        half = len(rows) // 2
        # cross: pairs of chunk k as the i side, plus 1000 per pair with j in chunk k.
        a = [k for k in rows if k < half and rows[k][2] % 1000 > 0]
        a_rest = [k for k in rows if k < half and rows[k][2] % 1000 == 0]
        b = [k for k in rows if k >= half and rows[k][2] >= 1000]
        b_rest = [k for k in rows if k >= half and rows[k][2] < 1000]

        def mean(ks, i):
            return sum(rows[k][i] for k in ks) / len(ks)

        pa, ga = mean(a, 0) / mean(a_rest, 0), mean(b, 1) / mean(b_rest, 1)
        excess = (mean(a, 0) - mean(a_rest, 0)) * len(a) + (mean(b, 1) - mean(b_rest, 1)) * len(b)
        print(f"{path}: pair A cross/other {pa:.2f}, gather B cross/other {ga:.2f}, "
              f"excess {excess / 1e3:+.1f} us per step ({len(a)} and {len(b)} chunks)")


if __name__ == "__main__":
    main()
