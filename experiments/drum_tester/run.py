#!/usr/bin/env python3
"""Runs the drum-tester reference case and writes its summary (stdlib only).

For each speed: `drumcal simulate` of experiments/drum_tester/scenario_<rpm>rpm.toml (backlit
frames every 0.1 s), then `drumcal measure repose --window 0.2` over the frames from the
scenario's measuring start on: the central-chord angle, a line over the columns within +-0.2 R
of the drum centre, as the drum tester's software reports it. Runs the speeds side by side
(one thread each) and resumes an interrupted simulation from its checkpoint.

    python3 experiments/drum_tester/run.py [--rpm 15 45] [--out results/drum_tester]
        [--summary results/reference/drum_tester/summary.json] [--drumcal target/release/drumcal]
"""

import argparse
import json
import statistics
import subprocess
import sys
import time
import tomllib
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
# Frames at or after this time are measured (the bed has reached its steady motion: see
# README.md for the angle over time).
MEASURE_FROM_S = {15: 1.0, 45: 0.8}


def simulate(drumcal, rpm, out, cache):
    scenario = HERE / f"scenario_{rpm}rpm.toml"
    cmd = [drumcal, "simulate", str(scenario), "--out", str(out), "--cache", str(cache),
           "--progress-interval", "60"]
    if (out / "checkpoint.json").exists():
        cmd.append("--resume")
    log = open(out.parent / f"{rpm}rpm.log", "a")
    print(" ".join(cmd), file=sys.stderr)
    return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)


def out_wall(out):
    f = out / "wall_s.txt"
    return float(f.read_text()) if f.exists() else 0.0


def measure(drumcal, rpm, out):
    frames = sorted((out / "frames").glob("frame_*.png"))
    picked = []
    for f in frames:
        meta = json.loads(f.with_suffix(".json").read_text())
        if meta["time_s"] >= MEASURE_FROM_S[rpm] - 1e-9:
            picked.append(str(f))
    if len(picked) < 3:
        raise SystemExit(f"{out}: only {len(picked)} frames after {MEASURE_FROM_S[rpm]} s")
    res = subprocess.run(
        [drumcal, "measure", "repose", "--json", "--window", "0.2", "--bed", "dark", *picked],
        capture_output=True, text=True, check=True)
    images = json.loads(res.stdout)["images"]
    angles = [i["angle_deg"] for i in images if i.get("angle_deg") is not None]
    return angles, len(picked)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rpm", type=int, nargs="+", default=[15, 45])
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "drum_tester")
    ap.add_argument("--summary", type=Path,
                    default=ROOT / "results" / "reference" / "drum_tester" / "summary.json")
    ap.add_argument("--drumcal", default=str(ROOT / "target" / "release" / "drumcal"))
    ap.add_argument("--measure-only", action="store_true",
                    help="measure finished runs again without simulating")
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    runs = {rpm: a.out / f"{rpm}rpm" for rpm in a.rpm}
    if not a.measure_only:
        cache = a.out / "cache"
        cache.mkdir(exist_ok=True)
        started, procs = {}, {}
        for k, (rpm, out) in enumerate(runs.items()):
            # Every speed starts from the same settled bed: the first settles it, the others
            # start once it is in the cache (instead of settling it again side by side).
            while k > 0 and not list(cache.glob("bed-*.json")):
                if procs[a.rpm[0]].poll() is not None:
                    break
                time.sleep(5)
            out.mkdir(parents=True, exist_ok=True)
            started[rpm] = time.time()
            procs[rpm] = simulate(a.drumcal, rpm, out, cache)
        # Each speed's wall time ends when its own process does.
        failed = []
        while procs:
            for rpm, p in list(procs.items()):
                if p.poll() is None:
                    continue
                wall = out_wall(runs[rpm]) + time.time() - started[rpm]
                (runs[rpm] / "wall_s.txt").write_text(f"{wall:.1f}\n")
                if p.returncode != 0:
                    failed.append(f"{rpm} rpm (exit {p.returncode}, see {a.out / f'{rpm}rpm.log'})")
                del procs[rpm]
            time.sleep(2)
        if failed:
            raise SystemExit(f"simulate failed at {', '.join(failed)}; run again to resume")
    cases = []
    for rpm, out in runs.items():
        summary = json.loads((out / "summary.json").read_text())
        scenario = tomllib.loads((HERE / f"scenario_{rpm}rpm.toml").read_text())
        angles, frames = measure(a.drumcal, rpm, out)
        cases.append({
            "rpm": rpm,
            "central_angle_deg": round(statistics.mean(angles), 2),
            "std_deg": round(statistics.stdev(angles), 2),
            "frames": frames,
            "measured_from_s": MEASURE_FROM_S[rpm],
            "particles": summary["particles"],
            "simulated_s": scenario["run"]["seconds"],
            "dt_s": summary["dt"],
            # Wall time of the `simulate` process(es), the first speed's settling included.
            "wall_s": out_wall(out),
        })
        print(f"{rpm} rpm: {cases[-1]['central_angle_deg']} +- {cases[-1]['std_deg']} deg "
              f"over {frames} frames", file=sys.stderr)
    a.summary.parent.mkdir(parents=True, exist_ok=True)
    # Speeds not run this time keep their recorded case.
    if a.summary.exists():
        ran = {c["rpm"] for c in cases}
        kept = [c for c in json.loads(a.summary.read_text()).get("cases", []) if c["rpm"] not in ran]
        cases = sorted(cases + kept, key=lambda c: c["rpm"])
    a.summary.write_text(json.dumps({"cases": cases}, indent=2) + "\n")
    print(a.summary)


if __name__ == "__main__":
    main()
