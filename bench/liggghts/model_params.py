#!/usr/bin/env python3
"""LIGGGHTS 3.8 material coefficients equivalent to drumcal's contact law (stdlib only).

Reads a drumcal material file (default calibration/materials/beech_dry.toml) and prints the
`fix property/global` lines for a LIGGGHTS input with atom type 1 = particles and type 2 = wall.
With --check FILE it verifies that FILE contains exactly those lines (run.sh does this so that the
hard-coded values in plain_drum.in cannot drift from the material file).

Mapping (details in README.md):

* Young's modulus and Poisson ratio: copied. LIGGGHTS' Y* and G* are the same formulas as
  drumcal's E* and G* (docs/guide.md 1.1), so k_n = 4/3 E* sqrt(R* d) and k_t = 8 G* sqrt(R* d) agree.
* Restitution: drumcal damps with eta_n = alpha_n sqrt(m* k_n), k_n = 4/3 E* sqrt(R* d), and solves
  alpha_n(e) from the Hertz-Tsuji collision ODE. LIGGGHTS hertz damps with
  gamma_n = 2 sqrt(5/6) |beta| sqrt(m* S_n), S_n = 2 E* sqrt(R* d), beta = ln e / sqrt(ln^2 e + pi^2)
  (a linear-spring formula). Both are proportional to sqrt(m* E* sqrt(R* d)); they are equal when
  |beta| = alpha_n / sqrt(5). We therefore give LIGGGHTS the restitution e_L that yields that beta,
  so both codes apply the *same* damping force (e_L != e; with e_L LIGGGHTS reproduces e in a
  head-on collision, as drumcal does).
* Sliding friction: copied.
* Rolling friction: drumcal's coefficient is a length mu_r (m) multiplying |F_n|; LIGGGHTS cdt
  uses a dimensionless rmu times R*. rmu = mu_r / R*, exact for the modal diameter (9.9 mm):
  R* = R/2 for particle-particle, R* = R for particle-wall.
"""

import argparse
import math
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_MATERIAL = ROOT / "calibration" / "materials" / "beech_dry.toml"


def restitution_for_alpha(alpha, h=2.0e-4):
    """drumcal's dem::damping::restitution_for_alpha: X'' = -X^1.5 - alpha X^0.25 X', RK4,
    force clipped at zero, X(0)=0, X'(0)=1; returns -X'(end)."""

    def accel(x, v):
        if x <= 0.0:
            return 0.0
        f = x * math.sqrt(x) + alpha * math.sqrt(math.sqrt(x)) * v
        return -max(f, 0.0)

    x, v = 0.0, 1.0
    for _ in range(10_000_000):
        k1x, k1v = v, accel(x, v)
        k2x, k2v = v + 0.5 * h * k1v, accel(x + 0.5 * h * k1x, v + 0.5 * h * k1v)
        k3x, k3v = v + 0.5 * h * k2v, accel(x + 0.5 * h * k2x, v + 0.5 * h * k2v)
        k4x, k4v = v + h * k3v, accel(x + h * k3x, v + h * k3v)
        xn = x + h / 6.0 * (k1x + 2 * k2x + 2 * k3x + k4x)
        vn = v + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
        if vn < 0.0 and (xn <= 0.0 or accel(xn, vn) == 0.0):
            return -vn
        x, v = xn, vn
    return 0.0


def alpha_for_restitution(e):
    """drumcal's dem::damping::alpha_for_restitution (bracket, then bisection)."""
    if e >= 1.0:
        return 0.0
    lo, hi = 0.0, 1.0
    while restitution_for_alpha(hi) > e:
        lo, hi = hi, hi * 2.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if restitution_for_alpha(mid) > e:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-7 * hi:
            break
    return 0.5 * (lo + hi)


def liggghts_restitution(alpha):
    """Restitution to give LIGGGHTS hertz so that its gamma_n equals drumcal's eta_n."""
    beta = alpha / math.sqrt(5.0)
    if beta >= 1.0:
        raise ValueError(f"alpha_n = {alpha} has no LIGGGHTS equivalent (beta >= 1)")
    return math.exp(-math.pi * beta / math.sqrt(1.0 - beta * beta))


def rolling_dimensionless(rolling, r_eff):
    unit = rolling.get("unit", "m")
    c = rolling["coefficient"]
    if unit == "m":
        return c / r_eff
    if unit == "radius":
        return c
    raise ValueError(f"unknown rolling unit {unit!r}")


def compute(material_path):
    m = tomllib.loads(Path(material_path).read_text())
    p, w = m["particle"], m["wall"]
    pp, pw = m["particle_particle"], m["particle_wall"]
    # Modal diameter (largest fraction) for the rolling conversion.
    k = max(range(len(p["size_fractions"])), key=lambda i: p["size_fractions"][i])
    r_mode = 0.5e-3 * p["size_classes_mm"][k]
    a_pp = alpha_for_restitution(pp["restitution"])
    a_pw = alpha_for_restitution(pw["restitution"])
    out = {
        "density": p["density"],
        "E": (p["youngs_modulus"], w["youngs_modulus"]),
        "nu": (p["poisson_ratio"], w["poisson_ratio"]),
        "e": (pp["restitution"], pw["restitution"]),
        "alpha": (a_pp, a_pw),
        "e_liggghts": (liggghts_restitution(a_pp), liggghts_restitution(a_pw)),
        "mu": (pp["sliding_friction"], pw["sliding_friction"]),
        "mu_r_m": (pp["rolling"]["coefficient"], pw["rolling"]["coefficient"]),
        "r_mode": r_mode,
        "rmu": (
            rolling_dimensionless(pp["rolling"], 0.5 * r_mode),
            rolling_dimensionless(pw["rolling"], r_mode),
        ),
    }
    return out


def fix_lines(c):
    """The property/global lines (type 1 = particle, type 2 = wall; the wall-wall entry is unused
    and set equal to the particle-wall one)."""

    def pair(v):
        pp, pw = v
        return f"{pp:.6g} {pw:.6g} {pw:.6g} {pw:.6g}"

    return [
        f"fix m1 all property/global youngsModulus peratomtype {c['E'][0]:.6g} {c['E'][1]:.6g}",
        f"fix m2 all property/global poissonsRatio peratomtype {c['nu'][0]:.6g} {c['nu'][1]:.6g}",
        f"fix m3 all property/global coefficientRestitution peratomtypepair 2 {pair(c['e_liggghts'])}",
        f"fix m4 all property/global coefficientFriction peratomtypepair 2 {pair(c['mu'])}",
        f"fix m5 all property/global coefficientRollingFriction peratomtypepair 2 {pair(c['rmu'])}",
    ]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--material", default=str(DEFAULT_MATERIAL))
    ap.add_argument("--check", metavar="INPUT", help="verify INPUT contains the lines")
    args = ap.parse_args()
    c = compute(args.material)
    lines = fix_lines(c)
    if args.check:
        text = [" ".join(l.split()) for l in Path(args.check).read_text().splitlines()]
        missing = [l for l in lines if " ".join(l.split()) not in text]
        if missing:
            print(f"{args.check} does not match {args.material}; expected:", file=sys.stderr)
            for l in missing:
                print("  " + l, file=sys.stderr)
            sys.exit(1)
        print(f"{args.check}: material lines match {Path(args.material).name}")
        return
    print(f"# from {args.material}")
    print(f"# alpha_n (drumcal): PP {c['alpha'][0]:.6f}  PW {c['alpha'][1]:.6f}")
    print(f"# restitution: drumcal PP {c['e'][0]} PW {c['e'][1]} -> LIGGGHTS input "
          f"PP {c['e_liggghts'][0]:.6g} PW {c['e_liggghts'][1]:.6g} (same damping force)")
    print(f"# rolling: drumcal mu_r PP {c['mu_r_m'][0]} m PW {c['mu_r_m'][1]} m -> cdt rmu "
          f"PP {c['rmu'][0]:.6g} (R* = {0.5 * c['r_mode']:.5g} m) PW {c['rmu'][1]:.6g} "
          f"(R* = {c['r_mode']:.5g} m)")
    for l in lines:
        print(l)


if __name__ == "__main__":
    main()
