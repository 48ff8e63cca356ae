#!/usr/bin/env bash
# Time per step and detection time per step with the reused candidate list (issue 13,
# parts 3 and 4), against older builds, on 1 and 2 ranks. Writes results.csv here (one row
# per run), then ratios.csv and detect_reuse.png (plot.py).
#
#   runs/detect_reuse/run.sh            # REPS=3 rounds; ~10 minutes on this machine
#
# Variants (binaries): ref = 7058a50 (REF, the build the issue measured), main = the branch
# point (MAIN), off = this build with -cd_detect_reuse off -cd_measure all (the old
# behaviour in the new code), new = this build with its defaults (-cd_detect_reuse auto,
# -cd_measure auto). The runs are interleaved: every round runs each configuration with
# all variants back to back (in a rotated order), so that a slow period of the shared
# machine hits every variant of a configuration; ratios are taken within a round.
# Figures from the JSON summary: time_total / steps (the step loop, recorders included),
# time_detect / steps (rank 0), time_measure / steps, and the detect_reuse block.
set -uo pipefail
cd "$(dirname "$0")"
NEW=${NEW:-../../build/nscd-sim}
REF=${REF:-/work/ref/build/nscd-sim}
MAIN=${MAIN:-/tmp/nscd-main/nscd-sim}
REPS=${REPS:-3}
OUT=${OUT:-results.csv}
T=$(mktemp -d)
# The packing is compressed once (its preparation is not what is measured) and loaded by
# every variant.
PACK=${PACK:-/tmp/nscd-detect-reuse-pk4000.h5}
[ -f "$PACK" ] || nice -n 19 "$NEW" -cd_scene packing -cd_n 4000 -cd_packing_prep compress -cd_steps 0 -cd_quiet -cd_output "${PACK%.h5}" > /dev/null
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
# name|steps|scene options (-cd_lb_threshold -1: the same cuts for every variant)
CONFIGS=(
  "gas1e4|100|-cd_scene gas -cd_n 10000"
  "gas1e5|50|-cd_scene gas -cd_n 100000"
  "packing|50|-cd_scene packing -cd_n 4000 -cd_load $PACK"
  "shear511|500|-cd_scene shear -cd_n 511"
  "lattice|30|-cd_scene lattice -cd_n 10000"
)
VARIANTS=(ref main off new)
echo "round,config,ranks,variant,git_rev,steps,contacts,time_per_step,detect_per_step,measure_per_step,solve_per_step,list_builds,reuse_steps,skin,candidates,measurements_taken,load1" > "$OUT"
for r in $(seq 1 "$REPS"); do
  for cfg in "${CONFIGS[@]}"; do
    IFS='|' read -r name steps args <<< "$cfg"
    for np in 1 2; do
      # rotate the order of the variants from round to round
      ord=("${VARIANTS[@]:$((r % 4))}" "${VARIANTS[@]:0:$((r % 4))}")
      for v in "${ord[@]}"; do
        case $v in
          ref) bin=$REF; extra="" ;;
          main) bin=$MAIN; extra="" ;;
          off) bin=$NEW; extra="-cd_detect_reuse off -cd_measure all" ;;
          new) bin=$NEW; extra="" ;;
        esac
        load=$(cut -d' ' -f1 /proc/loadavg)
        nice -n 19 mpiexec -n $np --oversubscribe "$bin" $args -cd_steps "$steps" -cd_lb_threshold -1 -cd_quiet $extra \
          -cd_summary "$T/s.json" > "$T/log" 2>&1 || { echo "run failed: $v $name np$np"; continue; }
        /usr/bin/python3 - "$T/s.json" "$r,$name,$np,$v" "$load" >> "$OUT" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
s = max(1, d["steps"])
dr = d.get("detect_reuse", {})
print("%s,%s,%d,%d,%.6g,%.6g,%.6g,%.6g,%s,%s,%s,%s,%s,%s" % (
    sys.argv[2], d["git_rev"], d["steps"], d["contacts"], d["time_total"] / s, d["time_detect"] / s, d["time_measure"] / s,
    d["time_solve"] / s, dr.get("list_builds", ""), dr.get("reuse_steps", ""), dr.get("skin_last", ""),
    dr.get("candidates_last", ""), d.get("measurements_taken", "true"), sys.argv[3]))
PY
      done
    done
  done
done
rm -rf "$T"
/usr/bin/python3 plot.py "$OUT"
