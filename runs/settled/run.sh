#!/bin/bash
# Settled rows (issue 13 part 2, -cd_settled): work and time per step with and without.
#   runs/settled/run.sh BUILD_DIR [OUT_DIR]     (env: REPS=3, NPS="1 2", SHEAR_STEPS=300,
#                                                STAT_STEPS=3000, SEEDS="1 2 3", STAGES="work stats")
# work:  every configuration of CONFIGS, off and on interleaved, REPS times, NPS ranks;
#        one CSV row per run (work.csv) with `uptime`'s 1-minute load at its start.
# stats: the shear cell (511 disks) for STAT_STEPS steps per seed, off and on: mu_eff,
#        solid fraction (time averages after 30% of the run, with their errors; stats.csv).
# Ratios and medians: runs/settled/summary.py.
B=${1:?build dir}; O=${2:-$(dirname "$0")}
REPS=${REPS:-3}; NPS=${NPS:-"1 2"}; SHEAR_STEPS=${SHEAR_STEPS:-300}; STAT_STEPS=${STAT_STEPS:-3000}
SEEDS=${SEEDS:-"1 2 3"}; STAGES=${STAGES:-"work stats"}
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
T=$(mktemp -d); rev=$(git -C "$(dirname "$0")" rev-parse --short HEAD)
CONFIGS=("packing_small|-cd_load /work/packings/fig97_small.h5 -cd_steps 1 -cd_from_scratch -cd_max_sweeps 100000"
         "packing_medium|-cd_load /work/packings/fig97_medium.h5 -cd_steps 1 -cd_from_scratch -cd_max_sweeps 100000"
         "packing_medium_10|-cd_load /work/packings/fig97_medium.h5 -cd_steps 10 -cd_max_sweeps 100000"
         "shear511|-cd_scene shear -cd_n 511 -cd_steps $SHEAR_STEPS")
row() {  # row CSV NAME NP MODE REP LOAD JSON
  /usr/bin/python3 - "$@" <<'PY'
import json, sys, os
csvf, name, np_, mode, rep, load, js, rev = sys.argv[1:9]
d = json.load(open(js)); st = d["settled"]; isl = d["islands"]
new = not os.path.exists(csvf)
with open(csvf, "a") as f:
    if new: f.write("git_rev,config,ranks,settled,rep,load1,steps,sweeps,row_updates,row_updates_full,skipped_fraction,time_sweeps,time_solve,time_total,time_per_step,error_last,not_converged\n")
    s = d["steps"]
    f.write("%s,%s,%s,%s,%s,%s,%d,%d,%.0f,%.0f,%.4f,%.4f,%.4f,%.4f,%.6f,%.3e,%d\n" % (rev, name, np_, mode, rep, load, s, d["sweeps_total"], d["contact_updates"],
            isl["row_updates_full"], st["skipped_fraction"], d["time_sweeps"], d["time_solve"], d["time_total"], d["time_total"] / max(s, 1), d["error_last"], d["not_converged_steps"]))
PY
}
if [[ " $STAGES " == *" work "* ]]; then
  for rep in $(seq $REPS); do for cfg in "${CONFIGS[@]}"; do for np in $NPS; do for mode in off on; do
    name=${cfg%%|*}; args=${cfg#*|}; flag=""; [ $mode = on ] && flag="-cd_settled"
    load=$(uptime | sed 's/.*load average: //; s/,.*//')
    nice -n 19 mpiexec -n $np --oversubscribe "$B/nscd-sim" $args $flag -cd_quiet -cd_summary $T/w.json > $T/w.log 2>&1 \
      && row "$O/work.csv" $name $np $mode $rep $load $T/w.json $rev || { echo "failed: $name $np $mode"; tail -3 $T/w.log; }
  done; done; done; done
fi
if [[ " $STAGES " == *" stats "* ]]; then
  for seed in $SEEDS; do for mode in off on; do
    flag=""; [ $mode = on ] && flag="-cd_settled"
    load=$(uptime | sed 's/.*load average: //; s/,.*//')
    nice -n 19 "$B/nscd-sim" -cd_scene shear -cd_n 511 -cd_steps $STAT_STEPS -cd_seed $seed -cd_steady fraction -cd_steady_fraction 0.3 $flag -cd_quiet -cd_summary $T/s.json > $T/s.log 2>&1 || { echo "failed: stats $seed $mode"; continue; }
    /usr/bin/python3 - "$O/stats.csv" $seed $mode $load $T/s.json $rev <<'PY'
import json, sys, os
csvf, seed, mode, load, js, rev = sys.argv[1:7]
d = json.load(open(js)); m = d["measurements"]
new = not os.path.exists(csvf)
with open(csvf, "a") as f:
    if new: f.write("git_rev,seed,settled,load1,steps,time,mu_eff,mu_eff_error,solid_fraction,solid_fraction_error,coordination,row_updates,row_updates_full,skipped_fraction,time_sweeps,time_total,not_converged\n")
    f.write("%s,%s,%s,%s,%d,%.1f,%.5f,%.5f,%.5f,%.5f,%.4f,%.0f,%.0f,%.4f,%.3f,%.3f,%d\n" % (rev, seed, mode, load, d["steps"], d["time"], m["mu_eff_stress"], m["mu_eff_stress_error"],
            m["solid_fraction"], m["solid_fraction_error"], m["coordination"], d["contact_updates"], d["islands"]["row_updates_full"], d["settled"]["skipped_fraction"],
            d["time_sweeps"], d["time_total"], d["not_converged_steps"]))
PY
  done; done
fi
rm -rf $T
