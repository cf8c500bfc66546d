#!/usr/bin/env bash
# The Slurm executor's overhead on this cluster (docs/performance.md), submit to result:
#  1. an array of N trivial tasks (`true`): `sbatch --wait` from submission to the end;
#  2. a tiny calibration (2 points, 5 evaluations in 3 arrays, 0.3 s simulated per point)
#     with --executor local and --executor slurm: the difference per array and per task.
# Usage: scripts/slurm_overhead.sh [N]   (a cluster up: ci/slurm-up.sh; drumcal built)
set -euo pipefail
cd "$(dirname "$0")/.."
B=${DRUMCAL:-$PWD/target/release/drumcal}
N=${1:-10}
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
now() { date +%s%N; }
ms() { echo $(( ($2 - $1) / 1000000 )); }

# (Not `sbatch --wait`: it polls at growing intervals.)
for n in 1 "$N"; do
    t0=$(now)
    id=$(sbatch --parsable --output=/dev/null --array=0-$((n - 1)) --wrap true)
    while [ -n "$(squeue -h -j "${id%%;*}" -o %i 2>/dev/null)" ]; do sleep 0.05; done
    t1=$(now)
    echo "trivial array of $n tasks: $(ms "$t0" "$t1") ms from sbatch to its end"
done

point() {
    printf '[[experiment]]\ndrum = { configuration = "0L+0I", diameter_m = 0.1, length_m = 0.03 }\n'
    printf 'particles = 40\nrpm = %s\nmeasured = { mean_deg = %s }\n' "$1" "$2"
}
{
    printf 'name = "tiny"\nmaterial = "dry"\n'
    point 10.0 30.0
    point 20.0 33.0
    printf '[parameters]\nsliding_friction_pp = { min = 0.1, max = 0.8 }\n'
    printf '[solver]\nevaluations = 5\ninitial_points = 3\nsensitivity = false\nx_tolerance = 0.0\n'
    printf '[simulation]\nwarmup_s = 0.1\nmeasure_s = 0.2\nframe_interval_s = 0.1\nframe_size = 64\n'
    printf '[executor]\npoll_s = 0.2\n'
} > "$T/tiny.toml"
# The beds first, so that neither run settles them.
"$B" calibrate "$T/tiny.toml" --out "$T/warm" --cache "$T/cache" >/dev/null 2>&1
t0=$(now)
"$B" calibrate "$T/tiny.toml" --out "$T/local" --cache "$T/cache" >/dev/null 2>&1
t1=$(now)
"$B" calibrate "$T/tiny.toml" --out "$T/slurm" --cache "$T/cache" --executor slurm >/dev/null 2>&1
t2=$(now)
arrays=$(grep -c '"job_id"' "$T/slurm/tiny/slurm/jobs.json")
tasks=$(ls "$T"/slurm/tiny/slurm/*.out | wc -l)
local_ms=$(ms "$t0" "$t1")
slurm_ms=$(ms "$t1" "$t2")
echo "tiny calibration: local $local_ms ms, slurm $slurm_ms ms ($arrays arrays, $tasks tasks)"
echo "overhead: $(( (slurm_ms - local_ms) / arrays )) ms per array (submit to result), \
$(( (slurm_ms - local_ms) / tasks )) ms per task"
cmp <(grep -v wall_s "$T/local/tiny/calibration.json") \
    <(grep -v wall_s "$T/slurm/tiny/calibration.json") && echo "calibration.json: identical but for wall_s"
