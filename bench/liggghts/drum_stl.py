#!/usr/bin/env python3
"""ASCII STL meshes of drumcal's plain drum (0L+0I) for LIGGGHTS (stdlib only).

Geometry as in src/drum/geometry.rs: axis along z through the origin, shell of inner radius R
(default diameter 0.5 m), front wall z = 0, back wall z = L (default 0.15 m). Writes

  shell.stl  the cylinder shell: a regular N-gon prism (vertices on the circle of radius R, so the
             facets lie inside the true circle by at most the sag R (1 - cos(pi/N)); N = 768 gives
             2.1 um, about a tenth of a typical wall overlap at E = 1e7 Pa), `--axial` facets along z
  front.stl  the disc z = 0 } polar meshes with --disc-segments rim vertices on the circle
  back.stl   the disc z = L } R / cos(pi / n) (so the polygon covers the whole shell circle),
                              rings coarsened inwards (n, n/2, ...) to elements of about --element m;
                              being planar, the discs are exact whatever their triangulation

Normals point into the drum. Units m.
"""

import argparse
import math
from pathlib import Path


def write_stl(path, name, tris):
    with open(path, "w") as f:
        f.write(f"solid {name}\n")
        for a, b, c in tris:
            u = [b[i] - a[i] for i in range(3)]
            v = [c[i] - a[i] for i in range(3)]
            n = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]
            ln = math.sqrt(sum(x * x for x in n)) or 1.0
            f.write("  facet normal {:.9e} {:.9e} {:.9e}\n    outer loop\n".format(*(x / ln for x in n)))
            for p in (a, b, c):
                f.write("      vertex {:.12e} {:.12e} {:.12e}\n".format(*p))
            f.write("    endloop\n  endfacet\n")
        f.write(f"endsolid {name}\n")


def ring(r, s, z):
    return [(r * math.cos(2 * math.pi * i / s), r * math.sin(2 * math.pi * i / s), z) for i in range(s)]


def shell(radius, length, n, axial):
    """Triangles of the shell, normals pointing inwards (towards the axis)."""
    zs = [length * k / axial for k in range(axial + 1)]
    rings = [ring(radius, n, z) for z in zs]
    tris = []
    for k in range(axial):
        lo, hi = rings[k], rings[k + 1]
        for i in range(n):
            j = (i + 1) % n
            # (lo_i, lo_j, hi_j) has normal (lo_j - lo_i) x (hi_j - lo_i): tangent x z = inward.
            tris.append((lo[i], lo[j], hi[j]))
            tris.append((lo[i], hi[j], hi[i]))
    return tris


def disc(radius, z, n, element, normal_up):
    """Polar mesh of the disc at height z with n rim vertices; normal +z if normal_up."""
    # Rings from the rim inwards: (radius, segments).
    rings = [(radius, n)]
    r, s = radius, n
    while True:
        chord = 2 * math.pi * r / s
        s_next = s // 2 if (s % 2 == 0 and s // 2 >= 6 and chord < element) else s
        dr = min(element, 2 * math.pi * r / s_next)
        r_next = r - dr
        if r_next < 0.5 * element or r_next <= 0:
            break
        rings.append((r_next, s_next))
        r, s = r_next, s_next
    pts = [ring(rr, ss, z) for rr, ss in rings]
    tris = []
    for (ro, so), (ri, si), outer, inner in zip(rings, rings[1:], pts, pts[1:]):
        if so == si:
            for i in range(si):
                j = (i + 1) % si
                tris.append((inner[i], outer[i], outer[j]))
                tris.append((inner[i], outer[j], inner[j]))
        else:  # so == 2 si
            for i in range(si):
                j = (i + 1) % si
                tris.append((inner[i], outer[2 * i], outer[2 * i + 1]))
                tris.append((inner[i], outer[2 * i + 1], inner[j]))
                tris.append((inner[j], outer[2 * i + 1], outer[(2 * i + 2) % so]))
    centre = (0.0, 0.0, z)
    last = pts[-1]
    for i in range(len(last)):
        tris.append((centre, last[i], last[(i + 1) % len(last)]))
    # Triangles above are counter-clockwise seen from +z (normal +z).
    if not normal_up:
        tris = [(a, c, b) for a, b, c in tris]
    return tris


def min_angle_deg(tris):
    best = 180.0
    for t in tris:
        for k in range(3):
            a, b, c = t[k], t[(k + 1) % 3], t[(k + 2) % 3]
            u = [b[i] - a[i] for i in range(3)]
            v = [c[i] - a[i] for i in range(3)]
            cu = sum(x * y for x, y in zip(u, v)) / math.sqrt(sum(x * x for x in u) * sum(x * x for x in v))
            best = min(best, math.degrees(math.acos(max(-1.0, min(1.0, cu)))))
    return best


def main():
    ap = argparse.ArgumentParser(description="STL meshes of the plain drum")
    ap.add_argument("--diameter", type=float, default=0.5, help="inner diameter, m")
    ap.add_argument("--length", type=float, default=0.15, help="length along z, m")
    ap.add_argument("--segments", type=int, default=768, help="facets around the shell")
    ap.add_argument("--axial", type=int, default=1, help="facets along z on the shell")
    ap.add_argument("--disc-segments", type=int, default=96, help="rim vertices of the end discs")
    ap.add_argument("--element", type=float, default=0.025, help="disc element size, m")
    ap.add_argument("--out", default=".", help="output folder")
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    r = 0.5 * a.diameter
    r_disc = r / math.cos(math.pi / a.disc_segments) * (1 + 1e-6)
    meshes = {
        "shell": shell(r, a.length, a.segments, a.axial),
        "front": disc(r_disc, 0.0, a.disc_segments, a.element, normal_up=True),
        "back": disc(r_disc, a.length, a.disc_segments, a.element, normal_up=False),
    }
    for name, tris in meshes.items():
        write_stl(out / f"{name}.stl", name, tris)
        print(f"{out / (name + '.stl')}: {len(tris)} triangles, smallest angle {min_angle_deg(tris):.2f} deg")
    print(f"shell sag R(1-cos(pi/N)) = {r * (1 - math.cos(math.pi / a.segments)) * 1e6:.2f} um, "
          f"chord {2 * r * math.sin(math.pi / a.segments) * 1e3:.2f} mm")


if __name__ == "__main__":
    main()
