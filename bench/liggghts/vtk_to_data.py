#!/usr/bin/env python3
"""Convert a drumcal particle snapshot (VTK XML PolyData .vtp) to a LIGGGHTS `read_data` file.

stdlib only. drumcal writes `DIR/vtk/particles_NNNNN.vtp` (`drumcal simulate --out DIR`); the
first one (00000) is the state at t = 0, i.e. the settled bed from results/cache that
`drumcal bench` also starts from. Arrays are base64 "binary" (uncompressed, UInt64 header, little
endian, header and data in one base64 block), see src/output/vtk.rs.

Written for `atom_style granular` (LIGGGHTS 3.8):
  Atoms:      atom-ID atom-type diameter density x y z
  Velocities: atom-ID vx vy vz omegax omegay omegaz
Particles get atom type 1 (drumcal material 0); type 2 is reserved for the walls. The density comes
from the material file (drumcal does not write it into the snapshot). Coordinates are drumcal's
world frame unchanged: drum axis z, front wall z = 0, back wall z = L, gravity -y.

Also writes a small JSON summary (particle count, radii, the Verlet skin drumcal would use, i.e.
0.3 x the smallest radius) next to the data file.
"""

import argparse
import base64
import json
import re
import struct
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
FORMATS = {"Float64": "d", "Float32": "f", "UInt64": "Q", "UInt32": "I", "UInt16": "H",
           "Int64": "q", "Int32": "i", "UInt8": "B"}


def read_vtp(path):
    """Returns {name: list of tuples}; the points array is named 'points'."""
    text = Path(path).read_text()
    if 'compressor=' in text.split("<PolyData", 1)[0]:
        sys.exit(f"{path}: compressed VTK is not supported")
    arrays = {}
    for m in re.finditer(r"<DataArray([^>]*)>([^<]*)</DataArray>", text):
        attrs = dict(re.findall(r'(\w+)="([^"]*)"', m.group(1)))
        if attrs.get("format") != "binary":
            sys.exit(f"{path}: array {attrs.get('Name')} is not base64 binary")
        raw = base64.b64decode(m.group(2).strip())
        nbytes = struct.unpack("<Q", raw[:8])[0]
        data = raw[8:8 + nbytes]
        code = FORMATS[attrs["type"]]
        count = nbytes // struct.calcsize(code)
        values = struct.unpack(f"<{count}{code}", data)
        ncomp = int(attrs.get("NumberOfComponents", "1"))
        name = attrs.get("Name", "points")
        arrays[name] = [tuple(values[i:i + ncomp]) for i in range(0, count, ncomp)]
    return arrays


def main():
    ap = argparse.ArgumentParser(description="drumcal .vtp snapshot -> LIGGGHTS data file")
    ap.add_argument("vtp", help="particles_00000.vtp written by drumcal simulate")
    ap.add_argument("out", help="LIGGGHTS data file to write")
    ap.add_argument("--material", default=str(ROOT / "calibration/materials/beech_dry.toml"))
    ap.add_argument("--radius", type=float, default=0.25, help="drum radius, m (box size)")
    ap.add_argument("--length", type=float, default=0.15, help="drum length, m (box size)")
    a = ap.parse_args()

    mat = tomllib.loads(Path(a.material).read_text())
    density = mat["particle"]["density"]
    arr = read_vtp(a.vtp)
    pos, rad = arr["points"], [r[0] for r in arr["radius"]]
    vel, omg = arr["velocity"], arr["angular_velocity"]
    mats = [m[0] for m in arr.get("material", [(0,)] * len(pos))]
    n = len(pos)
    if not (len(rad) == len(vel) == len(omg) == n):
        sys.exit(f"{a.vtp}: array lengths differ")
    if set(mats) != {0}:
        sys.exit(f"{a.vtp}: more than one particle material ({sorted(set(mats))}); not supported")
    # Every particle must lie inside the drum (else LIGGGHTS would lose it or see it outside walls).
    for i, ((x, y, z), r) in enumerate(zip(pos, rad)):
        if (x * x + y * y) ** 0.5 + r > a.radius * (1 + 1e-3) or z - r < -1e-4 or z + r > a.length + 1e-4:
            sys.exit(f"{a.vtp}: particle {i} at ({x}, {y}, {z}) r {r} is outside the drum")

    m = 0.01  # box margin, m; the box is fixed (boundary f f f) and holds the meshes
    lo_xy, hi_xy = -a.radius - m, a.radius + m
    with open(a.out, "w") as f:
        f.write(f"LIGGGHTS data file from drumcal snapshot {Path(a.vtp).name} (material {mat['name']})\n\n")
        f.write(f"{n} atoms\n2 atom types\n\n")
        f.write(f"{lo_xy:.6f} {hi_xy:.6f} xlo xhi\n{lo_xy:.6f} {hi_xy:.6f} ylo yhi\n")
        f.write(f"{-m:.6f} {a.length + m:.6f} zlo zhi\n\n")
        f.write("Atoms\n\n")
        for i, ((x, y, z), r) in enumerate(zip(pos, rad)):
            f.write(f"{i + 1} 1 {2 * r:.17g} {density:.17g} {x:.17g} {y:.17g} {z:.17g}\n")
        f.write("\nVelocities\n\n")
        for i, (v, w) in enumerate(zip(vel, omg)):
            f.write(f"{i + 1} {v[0]:.17g} {v[1]:.17g} {v[2]:.17g} {w[0]:.17g} {w[1]:.17g} {w[2]:.17g}\n")

    rmin, rmax = min(rad), max(rad)
    vmax = max((v[0] ** 2 + v[1] ** 2 + v[2] ** 2) ** 0.5 for v in vel)
    summary = {
        "source": str(a.vtp), "particles": n, "density": density,
        "r_min": rmin, "r_max": rmax, "skin": 0.3 * rmin, "v_max": vmax,
        "y_min": min(p[1] for p in pos), "y_max": max(p[1] for p in pos),
    }
    Path(a.out).with_suffix(".json").write_text(json.dumps(summary, indent=1) + "\n")
    print(f"{a.out}: {n} particles, r {rmin:.5g}..{rmax:.5g} m, density {density}, "
          f"max speed {vmax:.3g} m/s, skin 0.3 r_min = {0.3 * rmin:.6g} m")


if __name__ == "__main__":
    main()
