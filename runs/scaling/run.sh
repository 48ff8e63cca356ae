#!/usr/bin/env bash
# The thesis's Fig. 9.7 benchmark (9.5.1) on 1 and 2 real ranks and the performance model
# of issue 12 part 4. Writes here (runs/scaling/):
#   points.csv      every force-calculation run: system, rep, ranks, partition, sweeps,
#                   iteration-loop time (time_solve), its sweep part (max / min over
#                   ranks), contacts, boundary, ghosts, foreign, bytes per sweep, load average
#   overall.csv     the overall case (medium piston, load balancing on): whole-step times
#   pingpong.csv    MPI ping-pong / allreduce on this machine (alpha, beta), REPS batches
#   sfpingpong.csv  one PetscSF broadcast between the 2 ranks vs bytes (the model's
#                   PetscSF-priced messages)
#   lockstep.csv    pingpong.c's lockstep pattern (one sweep's exchange and reductions
#                   after a given work) before every repetition: the per-sweep cost of
#                   synchronisation on the machine as loaded during the runs
#   tupdate.csv     nscd-bench ns per contact update vs problem size (criterion I tracked)
#   fig97.md        the Fig. 9.7 table (medians of the interleaved pairs)
#   model_*.csv, *.png from model.py (validation, predicted strong and weak scaling)
# Every run is interleaved: repetition r runs 1 rank, 2 ranks orb, 2 ranks metis back to
# back, so that a slow period of this shared 2-core machine hits all three; the ratios are
# medians over the repetitions. `uptime`'s load average is recorded beside every timing.
#   REPS=7 SYSTEMS="small medium" PACK=/work/packings runs/scaling/run.sh
# Packings: PACK/fig97_NAME.h5 if it exists (prepared elsewhere), else CACHE/fig97_NAME.h5,
# built once with the preset (medium ~1 min, large: hours, not built unless BUILD_LARGE=1).
# STAGES (default "pingpong tupdate bench overall plumb vr model") picks the parts to run;
# QUIET_WAIT=S waits up to S s before each repetition for no other running process.
set -euo pipefail
cd "$(dirname "$0")"
HERE=$(pwd)
B=${B:-$HERE/../../build}
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
REPS=${REPS:-7}
SYSTEMS=${SYSTEMS:-"small medium large"}
PACK=${PACK:-/work/packings}
CACHE=${CACHE:-/work/packings-scaling}
STAGES=${STAGES:-"pingpong tupdate bench overall plumb vr model"}
OUT=${OUT:-$HERE/out}          # per-run JSON summaries (not committed)
PY=/usr/bin/python3
mkdir -p "$OUT" "$CACHE"
has() { case " $STAGES " in *" $1 "*) return 0;; esac; return 1; }
load1() { cut -d' ' -f1 /proc/loadavg; }
# Other processes running now at a nice level below 19 (they take cores from the timed
# ranks; the niced ones of other sessions mostly yield): recorded beside every timing.
competitors() { ps -eo stat=,ni=,comm= | awk '$1 ~ /^R/ && $2 < 19 && $3 != "ps" && $3 != "awk"' | wc -l; }
# QUIET_WAIT=S: before each repetition wait up to S seconds for a moment without
# competitors (sampled every second); the count at the start is recorded either way.
quiet_wait() { local t=0; while [ "$t" -lt "${QUIET_WAIT:-0}" ] && [ "$(competitors)" -gt 0 ]; do sleep 1; t=$((t + 1)); done; }

packing() {  # packing NAME -> path of fig97_NAME.h5 (built if missing and allowed), or ""
  local n=$1
  if [ -s "$PACK/fig97_$n.h5" ]; then echo "$PACK/fig97_$n.h5"; return; fi
  if [ ! -s "$CACHE/fig97_$n.h5" ]; then
    if [ "$n" = large ] && [ -z "${BUILD_LARGE:-}" ]; then echo ""; return; fi
    echo "building fig97_$n in $CACHE (nice)" >&2
    nice -n 19 "$B/nscd-sim" -cd_preset "fig97_$n" -cd_steps 0 -cd_packing_save "$CACHE/fig97_$n" \
      -cd_summary "$CACHE/fig97_${n}_prep.json" > "$CACHE/fig97_${n}_prep.log" 2>&1
  fi
  echo "$CACHE/fig97_$n.h5"
}

# 1. Ping-pong (alpha, beta of this machine's shared memory).
if has pingpong; then
  mpicc -O2 -o "$OUT/pingpong" pingpong.c
  echo "rep,load1,kind,bytes,reps,seconds_one_way" > pingpong.csv
  for r in $(seq 1 "$REPS"); do
    l=$(load1)
    mpiexec -n 2 --bind-to core "$OUT/pingpong" 1000 | tail -n +2 | sed "s/^/$r,$l,/" >> pingpong.csv
  done
  # The same through PetscSF (the solver's exchanges: packing, unpacking, both ranks at once)
  mpicc -O2 -o "$OUT/sfpingpong" sfpingpong.c $(pkg-config --cflags --libs PETSc)
  echo "rep,load1,kind,records,bytes,reps,seconds" > sfpingpong.csv
  for r in $(seq 1 "$REPS"); do
    l=$(load1)
    mpiexec -n 2 --bind-to core "$OUT/sfpingpong" 2000 | tail -n +2 | sed "s/^/$r,$l,/" >> sfpingpong.csv
  done
fi

# 2. ns per contact update vs problem size (the cache effect), the sweeps tracking
# criterion I as in the benchmark; bases of 500 and 2000 disks tiled in x.
if has tupdate; then
  # Both kernels: a distributed solve picks clip or branch by the GLOBAL row count (auto:
  # clip from 4096 rows), so a rank of a large system runs clip even on few local rows.
  echo "rep,load1,kernel,base,disks,contacts,ranks,order,sweeps,seconds,ns_per_contact_update,error_after,t_force,t_step,boundary_fraction,seconds_min" > tupdate.csv
  for r in $(seq 1 "${TREPS:-3}"); do
    for kern in branch clip; do
      for spec in "500:500,1000,2000" "2000:4000,8000,16000,32000,64000,128000,256000,512000,1000000"; do
        base=${spec%%:*}; sizes=${spec#*:}; l=$(load1)
        "$B/nscd-bench" -cd_n "$base" -cd_bench_sizes "$sizes" -cd_bench_orders blocked -cd_bench_sweeps 50 -cd_bench_steps 4 \
          -cd_bench_track -cd_nlgs_kernel $kern -cd_bench_base "$CACHE/bench_base$base" -cd_bench_csv "$OUT/tu.csv" > /dev/null
        tail -n +2 "$OUT/tu.csv" | sed "s/^/$r,$l,$kern,$base,/" >> tupdate.csv
      done
    done
  done
fi

# 3. The Fig. 9.7 benchmark: forces from zero impulses (-cd_from_scratch) on the loaded
# packing to the local criterion (4.2.4), one solve; load balancing off (static packing).
if has bench; then
  mpicc -O2 -o "$OUT/pingpong" pingpong.c
  [ -s lockstep.csv ] || echo "system,rep,load1,competitors,kind,work_us,iterations,seconds_per_sweep_beyond_work" > lockstep.csv
  grep -E "^(system|overall)," lockstep.csv > "$OUT/ls.csv" || true; cp "$OUT/ls.csv" lockstep.csv
  echo "system,rep,ranks,partition,load1,competitors,particles,contacts,sweeps,status,time_solve,time_sweeps_max,time_sweeps_min,time_exchange_max,time_step,boundary,boundary_fraction,ghosts,foreign,bytes_per_sweep,contact_imbalance,natives_max" > points.csv
  for r in $(seq 1 "$REPS"); do
    for s in $SYSTEMS; do
      f=$(packing "$s"); [ -n "$f" ] || { [ "$r" = 1 ] && echo "fig97_$s: no packing (skipped)"; continue; }
      quiet_wait
      # the per-sweep synchronisation cost on this machine right now (pingpong.c lockstep)
      mpiexec -n 2 --bind-to core "$OUT/pingpong" 1 lockstep | grep lockstep | sed "s/^/$s,$r,$(load1),$(competitors),/" >> lockstep.csv
      for cfg in "1 none" "2 orb" "2 metis"; do
        np=${cfg% *}; part=${cfg#* }; l=$(load1); c=$(competitors); j="$OUT/b_${s}_${np}_${part}_$r.json"
        mpiexec -n "$np" --bind-to core "$B/nscd-sim" -cd_load "$f" -cd_steps 1 -cd_from_scratch -cd_convergence local \
          -cd_max_sweeps 200000 -cd_lb_threshold -1 -cd_partition_type "${part/none/orb}" -cd_quiet -cd_summary "$j" > /dev/null
        $PY - "$j" "$s" "$r" "$np" "$part" "$l" "$c" >> points.csv <<'PY'
import json, sys
d = json.load(open(sys.argv[1])); p = d["partition"]
step = d["time_detect"] + d["time_assemble"] + d["time_solve"] + d["time_integrate"]
print(",".join(str(x) for x in [sys.argv[2], sys.argv[3], sys.argv[4], sys.argv[5], sys.argv[6], sys.argv[7], d["particles"], d["contacts"],
      d["sweeps_last"], d["status_last"], d["time_solve"], d["time_sweeps_max"], d["time_sweeps_min"], d["time_exchange_max"], step,
      p.get("boundary", 0), p["boundary_fraction"], p.get("ghosts", 0), p.get("foreign", 0), p["bytes_per_sweep"], p["contact_imbalance"],
      p.get("natives_max", d["particles"])]))
PY
      done
    done
  done
  tail -n +2 points.csv | wc -l | xargs echo "force-calculation runs:"
fi

# 4. The overall case (thesis 9.5.1, Fig. 9.7 open circles): the medium packing as a piston
# (top wall removed, gravity, the bottom wall pushed upwards), STEPS warm-started steps to
# the local criterion, ORB load balancing on measured times (the default threshold 0.1).
if has overall; then
  f=$(packing medium)
  mpicc -O2 -o "$OUT/pingpong" pingpong.c
  [ -s lockstep.csv ] || echo "system,rep,load1,competitors,kind,work_us,iterations,seconds_per_sweep_beyond_work" > lockstep.csv
  grep -v "^overall," lockstep.csv > "$OUT/ls.csv" || true; cp "$OUT/ls.csv" lockstep.csv
  echo "rep,ranks,partition,load1,competitors,steps,sweeps_total,time_solve,time_total,time_detect,time_assemble,time_integrate,time_measure,rebalances,migrated_last" > overall.csv
  for r in $(seq 1 "$REPS"); do
    quiet_wait
    mpiexec -n 2 --bind-to core "$OUT/pingpong" 1 lockstep | grep lockstep | sed "s/^/overall,$r,$(load1),$(competitors),/" >> lockstep.csv
    for cfg in "1 none" "2 orb"; do
      np=${cfg% *}; part=${cfg#* }; l=$(load1); c=$(competitors); j="$OUT/o_${np}_$r.json"
      mpiexec -n "$np" --bind-to core "$B/nscd-sim" -cd_scene piston -cd_load "$f" -cd_steps "${STEPS:-40}" -cd_convergence local \
        -cd_max_sweeps 200000 -cd_partition_type orb -cd_measure_every 1000000 -cd_quiet -cd_summary "$j" > /dev/null
      $PY - "$j" "$r" "$np" "$part" "$l" "$c" >> overall.csv <<'PY'
import json, sys
d = json.load(open(sys.argv[1])); p = d["partition"]
print(",".join(str(x) for x in [sys.argv[2], sys.argv[3], sys.argv[4], sys.argv[5], sys.argv[6], d["steps"], d["sweeps_total"], d["time_solve"], d["time_total"],
      d["time_detect"], d["time_assemble"], d["time_integrate"], d["time_measure"], p.get("rebalances", 0), p.get("migrated_last", 0)]))
PY
    done
  done
fi

# 5. The model's plumbing on real 1, 2 and 4 (oversubscribed: counts are real, times are
# not) ranks of the medium system: its sweeps and traffic, read as the model reads them.
if has plumb; then
  f=$(packing medium)
  for cfg in "1 orb" "2 orb" "2 metis" "4 orb" "4 metis"; do
    np=${cfg% *}; part=${cfg#* }
    nice -n 19 mpiexec -n "$np" --oversubscribe "$B/nscd-sim" -cd_load "$f" -cd_steps 1 -cd_from_scratch -cd_convergence local \
      -cd_max_sweeps 200000 -cd_lb_threshold -1 -cd_partition_type "$part" -cd_quiet -cd_summary "$OUT/plumb_medium_${np}_$part.json" > /dev/null
  done
fi

# 6. Sweeps and traffic for N up to 1024 from exact virtual ranks (nscd-sim
# -cd_virtual_ranks N: one process, the same partition, sweeps and impulses as N real
# ranks): forces from zero to the local criterion, orb and metis; JSON in vr/ (the model
# reads them; sweeps_vr.csv lists them). Counts only: run niced.
if has vr; then
  mkdir -p vr
  echo "system,partition,N,sweeps,status,rows,max_rows,foreign,ghosts,boundary_fraction,max_bytes_per_sweep,max_messages_per_sweep,reductions_per_sweep" > sweeps_vr.csv
  for s in $SYSTEMS; do
    f=$(packing "$s"); [ -n "$f" ] || continue
    case $s in small) NS="1 2 3 4 6 8 12 16 24 32 48 64";; *) NS="1 2 3 4 6 8 12 16 24 32 48 64 96 128 192 256 384 512 768 1024";; esac
    for part in orb metis; do
      for n in $NS; do
        j="vr/vr_${s}_${part}_$n.json"
        [ -s "$j" ] || nice -n 19 "$B/nscd-sim" -cd_load "$f" -cd_virtual_ranks "$n" -cd_from_scratch -cd_convergence local -cd_max_sweeps 200000 \
          -cd_lb_threshold -1 -cd_partition_type "$part" -cd_quiet -cd_summary "$j" > /dev/null 2> "vr/vr_${s}_${part}_$n.err" || { echo "virtual ranks $s $part $n failed: $(tail -1 vr/vr_${s}_${part}_$n.err)"; rm -f "$j"; continue; }
        rm -f "vr/vr_${s}_${part}_$n.err"
        $PY - "$j" "$s" "$part" "$n" >> sweeps_vr.csv <<'PY'
import json, sys
v = json.load(open(sys.argv[1]))["virtual_ranks"]
print(",".join(str(x) for x in [sys.argv[2], sys.argv[3], sys.argv[4], v["sweeps"], v["status"], v["rows"], v["max_rows"], v["foreign"], v["ghosts"],
      v["boundary_fraction"], v["max_bytes_per_sweep"], v["max_messages_per_sweep"], v["reductions_per_sweep"]]))
PY
      done
    done
  done
fi

# 7. The table, the model and the plots.
if has model; then
  $PY fig97.py
  $PY model.py
fi
