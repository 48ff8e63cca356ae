#!/usr/bin/env bash
# The two preparations of the packing scene side by side (issue 13, the compression's target;
# why -cd_packing_prep auto grows from 1000 disks on since session 9): for each size, the
# whole process's wall time of `-cd_steps 1` (the preparation plus one CD step at the
# scene's defaults, mu 0.5, tol 1e-4, 1000 sweeps), whether the preparation stopped at its
# cap, the solid fraction between the walls, the contacts carrying a force per disk after
# the step, and that step's sweeps and natural-map error. One rank.
#
#   runs/packing/compress_vs_grow.sh [SIM]      # ~1 min; writes runs/packing/compress_vs_grow.csv
#
# SIZES (default "500 1000 2000 4000"), REPS (1): the wall time is the median of REPS runs.
set -euo pipefail
cd "$(dirname "$0")"
SIM=${1:-../../build/nscd-sim}
SIZES=${SIZES:-"500 1000 2000 4000"}
REPS=${REPS:-1}
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
OUT=compress_vs_grow.csv
echo "n,prep,wall_s,prep_steps,capped,solid_fraction,active_per_disk,sweeps_step1,error_step1,git_rev" > "$OUT"
for n in $SIZES; do
  for prep in compress grow; do
    ts=()
    for r in $(seq 1 "$REPS"); do
      t0=$(date +%s.%N)
      "$SIM" -cd_scene packing -cd_n "$n" -cd_packing_prep "$prep" -cd_steps 1 -cd_quiet \
        -cd_summary "$T/s.json" -cd_output "$T/o" -cd_output_every 0 > "$T/log" 2>&1 || { echo "failed: $n $prep"; tail -3 "$T/log"; exit 1; }
      t1=$(date +%s.%N)
      ts+=("$(echo "$t1 - $t0" | bc)")
    done
    /usr/bin/python3 - "$T" "$n" "$prep" "${ts[@]}" >> "$OUT" <<'PY'
import json, statistics, sys
import h5py, numpy as np
T, n, prep, ts = sys.argv[1], int(sys.argv[2]), sys.argv[3], [float(x) for x in sys.argv[4:]]
d = json.load(open(T + "/s.json"))
g = h5py.File(T + "/o.h5", "r")["snapshots/000000"]
r = g["particles/radius"][:]
pos = g["walls/pos"][:]
box = g.attrs["box"]  # xlo, xhi, ylo, yhi (periodic in x: the packing's width)
Lx = float(box[1] - box[0])
phi = float(np.pi * (r ** 2).sum() / (Lx * (pos[1] - pos[0])))
print("%d,%s,%.3f,%d,%d,%.4f,%.3f,%d,%.3g,%s" % (n, prep, statistics.median(ts), d["prep_steps_done"], d["prep_capped"],
      phi, d["active_contacts"] / n, d["sweeps_last"], d["error_last"], d["git_rev"]))
PY
  done
done
column -s, -t "$OUT"
