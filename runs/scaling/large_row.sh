#!/usr/bin/env bash
# The Fig. 9.7 large row (thesis 9.5.1): forces from zero impulses to the local criterion
# on the 10^6-disk packing (fig97_large), real 1 and 2 ranks (orb, metis), REPS interleaved
# rounds; the iteration loop's time from the JSON summary. Writes large_points.csv here.
#
#   PACKING=/work/packings/fig97_large.h5 REPS=2 runs/scaling/large_row.sh
#   (the packing: runs/packing/run.sh large, ~35 min on 2 ranks; each round here ~11 min)
set -u
cd "$(dirname "$0")"
SIM=${SIM:-../../build/nscd-sim}
PACKING=${PACKING:-/work/packings/fig97_large.h5}
REPS=${REPS:-2}
OUT=${OUT:-out/large}
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
mkdir -p "$OUT"
[ "${CSV_ONLY:-0}" = 1 ] && REPS=0   # CSV_ONLY=1 OUT=dir: only the CSV of earlier runs
for rep in $(seq 1 "$REPS"); do
  for cfg in "1 orb" "2 orb" "2 metis"; do
    np=${cfg% *}; part=${cfg#* }; b="$OUT/b_${np}_${part}_$rep"
    { uptime; date; } > "$b.log"
    /usr/bin/time -v mpiexec -n "$np" --bind-to core "$SIM" -cd_load "$PACKING" -cd_steps 1 -cd_from_scratch -cd_convergence local \
      -cd_max_sweeps 400000 -cd_lb_threshold -1 -cd_partition_type "$part" -cd_summary "$b.json" >> "$b.log" 2>&1
    { uptime; date; } >> "$b.log"
  done
done
/usr/bin/python3 - "$OUT" > large_points.csv <<'PY'
import glob, json, os, re, sys
print("rep,ranks,partition,load1_before,contacts,sweeps,status,error,time_loop,time_sweeps_max,time_sweeps_min,boundary_fraction,bytes_per_sweep,peak_rss_kb,git_rev")
for j in sorted(glob.glob(os.path.join(sys.argv[1], "b_*.json"))):
    np_, part, rep = re.match(r".*b_(\d)_(\w+)_(\d+)\.json", j).groups()
    d = json.load(open(j)); p = d["partition"]; log = open(j[:-5] + ".log").read()
    load = re.search(r"load average: ([\d.]+)", log).group(1)
    rss = re.search(r"Maximum resident set size \(kbytes\): (\d+)", log).group(1)
    print(",".join(str(x) for x in [rep, np_, part, load, d["contacts"], d["sweeps_last"], d["status_last"], d["error_last"], d["time_solve"],
                                    d["time_sweeps_max"], d["time_sweeps_min"], p["boundary_fraction"], p["bytes_per_sweep"], rss, d["git_rev"]]))
PY
cat large_points.csv
