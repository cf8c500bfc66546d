#!/usr/bin/env python3
"""Run a command and report how busy the rest of the machine was meanwhile (stdlib, Linux).

usage: loadwatch.py LABEL LOGFILE -- COMMAND [ARGS...]

Measures wall time, the CPU time of the command and all its waited-for descendants (user + sys),
and the machine's total busy CPU time from /proc/stat over the same interval. The difference is
CPU time used by *other* processes; divided by the wall time it is the average number of cores
they took. On a shared 2-core VM a figure well above 0 means the timing was disturbed. The
hypervisor's steal time (CPU taken from this VM by the host) is reported too. One line
is appended to LOGFILE and printed on stderr; the command's exit status is passed on.
"""

import os
import resource
import subprocess
import sys
import time


def busy_seconds():
    """(busy, steal) CPU seconds of the whole machine so far."""
    with open("/proc/stat") as f:
        vals = [int(x) for x in f.readline().split()[1:]]
    # user nice system idle iowait irq softirq steal guest guest_nice
    busy = vals[0] + vals[1] + vals[2] + vals[5] + vals[6]
    steal = vals[7] if len(vals) > 7 else 0
    hz = os.sysconf("SC_CLK_TCK")
    return busy / hz, steal / hz


def main():
    if len(sys.argv) < 5 or sys.argv[3] != "--":
        sys.exit(__doc__)
    label, logfile, cmd = sys.argv[1], sys.argv[2], sys.argv[4:]
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    (b0, s0), t0 = busy_seconds(), time.monotonic()
    rc = subprocess.call(cmd)
    t1, (b1, s1) = time.monotonic(), busy_seconds()
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    own = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    wall = t1 - t0
    other = max(0.0, (b1 - b0) - own) / wall if wall > 0 else float("nan")
    steal = (s1 - s0) / wall if wall > 0 else float("nan")
    line = (f"[{label}] wall {wall:.2f} s, own CPU {own:.2f} s ({own / wall:.2f} cores), "
            f"other processes {other:.2f} cores on average (of {os.cpu_count()}), "
            f"hypervisor steal {steal:.2f} cores")
    print(line, file=sys.stderr)
    with open(logfile, "a") as f:
        f.write(line + "\n")
    sys.exit(rc)


if __name__ == "__main__":
    main()
