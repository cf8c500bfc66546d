#!/usr/bin/env python3
"""Side-by-side state check: drumcal `simulate` vs LIGGGHTS after the same number of steps.

Both start from the same settled bed at rest (drumcal's t = 0 snapshot) with the drum starting to
turn; drumcal's run length is (warm-up + timed) LIGGGHTS steps. Compared at the end: translational
and rotational kinetic energy, pair contacts, centre of mass, mean x velocity. Agreement to a few
per cent says that the LIGGGHTS input is the same physical problem (same bed, same walls turning
the same way, same contact law within the documented differences), so the timings compare like
with like. stdlib only.

usage: compare_state.py SIMULATE_DIR LIGGGHTS_LOG [LIGGGHTS_LOG ...]
"""

import csv
import re
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from vtk_to_data import read_vtp  # noqa: E402


def drumcal_end(sim_dir):
    sim_dir = Path(sim_dir)
    rows = list(csv.DictReader(open(sim_dir / "timeseries.csv")))
    last = rows[-1]
    snaps = sorted((sim_dir / "vtk").glob("particles_*.vtp"))
    arr = read_vtp(snaps[-1])
    pos, rad, vel = arr["points"], [r[0] for r in arr["radius"]], arr["velocity"]
    mass = [r ** 3 for r in rad]  # one density: mass ~ r^3
    mt = sum(mass)
    com = [sum(m * p[k] for m, p in zip(mass, pos)) / mt for k in range(3)]
    vcm_x = sum(m * v[0] for m, v in zip(mass, vel)) / mt
    inside = sum(1 for p, r in zip(pos, rad) if (p[0] ** 2 + p[1] ** 2) ** 0.5 < 0.2505 and -5e-4 < p[2] < 0.1505)
    return {
        "time_s": float(last["time_s"]),
        "atoms": len(pos),
        "inside": inside,
        "ke_trans": float(last["kinetic_translational_J"]),
        "ke_rot": float(last["kinetic_rotational_J"]),
        "pair_contacts": int(last["pair_contacts"]),
        "com_x": com[0],
        "com_y": com[1],
        "vcm_x": vcm_x,
        "snapshot": snaps[-1].name,
    }


def liggghts_end(log):
    text = Path(log).read_text()
    m = re.findall(r"^CHECK end: (.*)$", text, re.M)
    if not m:
        return None
    toks = m[-1].split()
    d = {toks[i]: float(toks[i + 1]) for i in range(0, len(toks) - 1, 2)}
    return d


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    dc = drumcal_end(sys.argv[1])
    cols = [("drumcal", dc)]
    for log in sys.argv[2:]:
        lg = liggghts_end(log)
        if lg is None:
            sys.exit(f"{log}: no 'CHECK end' line (run failed?)")
        cols.append((f"LIGGGHTS {Path(log).name.replace('log.liggghts.', '')}", lg))
    print(f"state after the same steps (drumcal t = {dc['time_s']:.6f} s, {dc['snapshot']}):")
    print(f"  {'quantity':<16}" + "".join(f"{name:>20}" for name, _ in cols))
    for key, fmt in [("atoms", "{:.0f}"), ("inside", "{:.0f}"), ("ke_trans", "{:.4e}"),
                     ("ke_rot", "{:.4e}"), ("pair_contacts", "{:.0f}"), ("com_x", "{:.5f}"),
                     ("com_y", "{:.5f}"), ("vcm_x", "{:.4f}")]:
        print(f"  {key:<16}" + "".join(f"{fmt.format(c[key]):>20}" for _, c in cols))


if __name__ == "__main__":
    main()
