#!/usr/bin/env bash
# Issue 14 part 2: plain nlgs against anderson(nlgs), before and after a change, on every
# 2D/3D problem at hand: the FCLIB files of tests/data and problems exported from the
# scenes with nscd-sim -cd_export (cached in WORK). 1 and 2 ranks, tol 1e-8, at most
# 100 000 sweeps, REPS interleaved rounds; writes points.csv here.
#
#   BEFORE=/path/nscd-solve AFTER=build/nscd-solve REPS=1 runs/acceleration/run.sh
set -u
cd "$(dirname "$0")"
ROOT=$(cd ../.. && pwd)
SIM=${SIM:-$ROOT/build/nscd-sim}
AFTER=${AFTER:-$ROOT/build/nscd-solve}
BEFORE=${BEFORE:-$AFTER}
WORK=${WORK:-/tmp/nscd_acc}
REPS=${REPS:-1}
TOL=${TOL:-1e-8}
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
mkdir -p "$WORK"
exp() { local name=$1; shift; [ -s "$WORK/$name.hdf5" ] || "$SIM" "$@" -cd_quiet -cd_export "$WORK/$name.hdf5" > "$WORK/$name.log" 2>&1 || echo "export $name failed"; }
exp chain64 -cd_scene chain -cd_n 64 -cd_steps 5
exp gas800 -cd_scene gas -cd_n 800 -cd_steps 30
exp lattice400 -cd_scene lattice -cd_n 400 -cd_steps 3
exp packing100 -cd_scene packing -cd_n 100 -cd_dt 0.02 -cd_steps 1 -cd_convergence natural -cd_tol 1e-6 -cd_max_sweeps 400000
exp packing400 -cd_scene packing -cd_n 400 -cd_steps 5
exp packing2000mu10 -cd_scene packing -cd_n 2000 -cd_packing_prep compress -cd_mu 10 -cd_steps 2
exp piston300 -cd_scene piston -cd_n 300 -cd_steps 10
exp shear511 -cd_scene shear -cd_n 511 -cd_steps 300
exp shear1023 -cd_scene shear -cd_n 1023 -cd_aspect 0.5 -cd_steps 200
FILES="$ROOT/tests/data/fclib/*.hdf5 $WORK/*.hdf5"
echo "rep,file,contacts,ranks,binary,solver,sweeps,status,error,time,races,off_sweep,restarts,load1" > points.csv
for rep in $(seq 1 "$REPS"); do
  for f in $FILES; do for np in 1 2; do
    for cfg in "after nlgs" "before anderson" "after anderson"; do
      bin=${cfg% *}; solver=${cfg#* }; B=$AFTER; [ "$bin" = before ] && B=$BEFORE
      load=$(cut -d' ' -f1 /proc/loadavg)
      mpiexec -n "$np" --oversubscribe "$B" "$f" -cd_solver_type "$solver" -cd_tol "$TOL" -cd_max_sweeps 100000 2>/dev/null | tail -1 |
        /usr/bin/python3 -c "
import json, sys
d = json.loads(sys.stdin.read())
print(','.join(str(x) for x in ['$rep', '$(basename "$f" .hdf5)', d['contacts'], $np, '$bin', '$solver', d['sweeps'], d['status'], '%.3e' % d['error'],
      '%.4f' % d['time'], d.get('anderson_races', ''), d.get('anderson_off_sweep', ''), d.get('anderson_restarts', ''), '$load']))" >> points.csv \
        || echo "$rep,$(basename "$f" .hdf5),,$np,$bin,$solver,,failed,,,,,,$load" >> points.csv
    done
  done; done
done
/usr/bin/python3 table.py points.csv
