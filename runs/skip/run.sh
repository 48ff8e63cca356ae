#!/usr/bin/env bash
# Issue 13's before/after study: time per step and contact updates per step of every scene,
# 7058a50 (before: the build the issue measured) against this build (after), each with its
# own defaults (so the after runs use islands auto, the candidate list auto and the
# measurements only when asked), at the same stopping criterion (the scene's default
# -cd_tol and test), on 1 and 2 ranks. Writes results.csv (one row per run), then
# summary.py prints the medians and ratios (table.md) and plots skip.png.
#
#   REF=/work/ref/build/nscd-sim runs/skip/run.sh      # REPS=3 rounds, ~15 min on 2 idle cores
#
# REF: a 7058a50 build (git worktree add --detach /work/ref 7058a50; cmake; build nscd-sim).
# NEW: this build (default ../../build/nscd-sim). PAUSE: a pkill -f pattern of processes to
# SIGSTOP during the runs (resumed at the end; e.g. the rheology study's binary), so that
# both cores are free. The rounds run the two builds back to back, alternating which goes
# first. The packing scenes load one packing (4000 disks, compressed once by NEW); the
# preparation itself is timed as the process's wall time, 1 rank only: "packing_prep" with
# each build's default (7058a50: the compression; this build: -cd_packing_prep auto, which
# grows packings from 1000 disks on since session 9) and "packing_prep_compress" with the
# compression on both (7058a50 has no -cd_packing_prep and ignores it). The loaded packing
# is a compressed one (as before session 9). ONLY: a regex of the configurations to run
# (e.g. ONLY=packing_prep; OUT=... to keep results.csv).
# Figures from the JSON summary: step = time_total / steps (the step loop, recorders
# included), updates = contact_updates / steps (row updates made, all ranks), sweeps =
# sweeps_total / steps, the last solve's error and the steps that did not converge.
set -uo pipefail
cd "$(dirname "$0")"
NEW=${NEW:-../../build/nscd-sim}
REF=${REF:?set REF to a 7058a50 nscd-sim}
REPS=${REPS:-3}
NPS=${NPS:-"1 2"}
OUT=${OUT:-results.csv}
PAUSE=${PAUSE:-}
ONLY=${ONLY:-}
T=$(mktemp -d)
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
resume() { [ -n "$PAUSE" ] && pkill -CONT -f "$PAUSE"; rm -rf "$T"; }
trap resume EXIT
[ -n "$PAUSE" ] && pkill -STOP -f "$PAUSE"
PACK=${PACK:-$T/pk4000.h5}
[ -f "$PACK" ] || { [ -n "$ONLY" ] && ! [[ packing4000 =~ $ONLY ]]; } || "$NEW" -cd_scene packing -cd_n 4000 -cd_packing_prep compress -cd_steps 0 -cd_quiet -cd_output "${PACK%.h5}" > /dev/null
CONFIGS=(
  "gas1e4|100|-cd_scene gas -cd_n 10000"
  "gas1e5|50|-cd_scene gas -cd_n 100000"
  "piston2000|200|-cd_scene piston -cd_n 2000"
  "packing4000|20|-cd_scene packing -cd_n 4000 -cd_load $PACK"
  "shear511|1000|-cd_scene shear -cd_n 511"
  "lattice1e4|30|-cd_scene lattice -cd_n 10000"
  "chain64|200|-cd_scene chain -cd_n 64"
  "packing_prep|0|-cd_scene packing -cd_n 4000"
  "packing_prep_compress|0|-cd_scene packing -cd_n 4000 -cd_packing_prep compress"
)
echo "round,config,ranks,build,git_rev,steps,step_s,wall_s,sweeps_per_step,updates_per_step,contacts,error_last,not_converged,prep_steps" > "$OUT"
for r in $(seq 1 "$REPS"); do
  for cfg in "${CONFIGS[@]}"; do
    IFS='|' read -r name steps args <<< "$cfg"
    [ -n "$ONLY" ] && ! [[ $name =~ $ONLY ]] && continue
    for np in $NPS; do
      [[ $name == packing_prep* ]] && [ "$np" != 1 ] && continue
      if [ $((r % 2)) = 1 ]; then order="ref new"; else order="new ref"; fi
      for b in $order; do
        bin=$REF; [ $b = new ] && bin=$NEW
        t0=$(date +%s.%N)
        mpiexec -n $np --oversubscribe "$bin" $args -cd_steps "$steps" -cd_lb_threshold -1 -cd_quiet \
          -cd_summary "$T/s.json" -cd_output "$T/o" -cd_output_every 0 > "$T/log" 2>&1 || { echo "run failed: $b $name np$np"; tail -3 "$T/log"; continue; }
        t1=$(date +%s.%N)
        /usr/bin/python3 - "$T/s.json" "$r,$name,$np,$b" "$(echo "$t1 - $t0" | bc)" >> "$OUT" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
s = d["steps"]
per = lambda x: x / s if s else float("nan")
print("%s,%s,%d,%.6g,%s,%.6g,%.6g,%d,%.3g,%d,%d" % (
    sys.argv[2], d["git_rev"], s, per(d["time_total"]), sys.argv[3], per(d["sweeps_total"]),
    per(d["contact_updates"]), d["contacts"], d["error_last"], d["not_converged_steps"], d.get("prep_steps_done", 0)))
PY
      done
    done
  done
done
/usr/bin/python3 summary.py "$OUT"
