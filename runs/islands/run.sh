#!/usr/bin/env bash
# Islands of the contact graph (issue 13 part 1, -cd_islands): time per step and contact
# updates per step with the islands off, auto (the default) and on (forced), on 1 and 2
# ranks, for the gas at 10^4 and 10^5 disks and a dense packing of 4000 disks. Writes
# results.csv here (one row per run) and prints the ratios per round (summary.py).
#
#   runs/islands/run.sh            # REPS=2 rounds; ~5 minutes on a quiet machine
#   REPS=3 NPS="1" GAS4_STEPS=50 GAS5_STEPS=20 PACK_STEPS=20 runs/islands/run.sh   # the round of docs/performance.md
# (TIMEOUT: seconds per run, 900; a run that takes longer is reported as failed)
#
# Every process runs under nice 19 (a shared 2-core machine); the rounds interleave the
# variants (rotated order) so that a slow period hits all variants of a configuration;
# load1 is /proc/loadavg's 1-minute load at the start of each run.
# Figures from the JSON summary: step = (time_detect + time_assemble + time_solve +
# time_integrate) / steps (rank 0), solve = time_solve / steps, updates = contact_updates
# / steps (row updates made, all ranks), full = row_updates_full / steps (what a sweep of
# every row would have made), and the islands block of the last solve.
set -uo pipefail
cd "$(dirname "$0")"
NEW=${NEW:-../../build/nscd-sim}
REPS=${REPS:-2}
NPS=${NPS:-"1 2"}
TIMEOUT=${TIMEOUT:-900}
OUT=${OUT:-results.csv}
T=$(mktemp -d)
PACK=${PACK:-/tmp/nscd-islands-pk4000.h5}
[ -f "$PACK" ] || nice -n 19 "$NEW" -cd_scene packing -cd_n 4000 -cd_steps 0 -cd_quiet -cd_output "${PACK%.h5}" > /dev/null
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
CONFIGS=(
  "gas1e4|${GAS4_STEPS:-100}|-cd_scene gas -cd_n 10000"
  "gas1e5|${GAS5_STEPS:-50}|-cd_scene gas -cd_n 100000"
  "packing4000|${PACK_STEPS:-50}|-cd_scene packing -cd_n 4000 -cd_load $PACK"
)
VARIANTS=(off auto on)
echo "round,config,ranks,variant,git_rev,steps,rows,time_per_step,solve_per_step,sweeps_per_step,updates_per_step,full_updates_per_step,saved_fraction,islands,largest,size_1,size_2_10,size_11_100,size_gt100,spanning,on_last,solves_reusing,time_islands_per_step,error_last,not_converged,load1" > "$OUT"
for r in $(seq 1 "$REPS"); do
  for cfg in "${CONFIGS[@]}"; do
    IFS='|' read -r name steps args <<< "$cfg"
    for np in $NPS; do
      ord=("${VARIANTS[@]:$((r % 3))}" "${VARIANTS[@]:0:$((r % 3))}")
      for v in "${ord[@]}"; do
        load=$(cut -d' ' -f1 /proc/loadavg)
        nice -n 19 timeout $TIMEOUT mpiexec -n $np --oversubscribe "$NEW" $args -cd_steps "$steps" -cd_lb_threshold -1 -cd_quiet -cd_islands $v \
          -cd_summary "$T/s.json" > "$T/log" 2>&1 || { echo "run failed: $v $name np$np"; continue; }
        /usr/bin/python3 - "$T/s.json" "$r,$name,$np,$v" "$load" >> "$OUT" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
s = max(1, d["steps"]); i = d["islands"]
step = (d["time_detect"] + d["time_assemble"] + d["time_solve"] + d["time_integrate"]) / s
print("%s,%s,%d,%d,%.6g,%.6g,%.4g,%.6g,%.6g,%.4f,%d,%d,%d,%d,%d,%d,%d,%d,%d,%.6g,%.3g,%d,%s" % (
    sys.argv[2], d["git_rev"], d["steps"], i["rows_last"], step, d["time_solve"] / s, d["sweeps_total"] / s,
    d["contact_updates"] / s, i["row_updates_full"] / s, i["saved_fraction"], i["islands_last"], i["largest"],
    i["size_1"], i["size_2_10"], i["size_11_100"], i["size_gt100"], i["spanning_ranks"], int(i["on_last"]),
    i["solves_reusing"], i["time_islands"] / s, d["error_last"], d["not_converged_steps"], sys.argv[3]))
PY
      done
    done
  done
done
rm -rf "$T"
/usr/bin/python3 summary.py "$OUT"
