#!/usr/bin/env bash
# Cost of one nlgs sweep on the assembled path (nscd-solve) per contact update, before and
# after a change (issue 14 part 1: the block CSR), on 2D packings exported by nscd-sim
# (-cd_export: 985, 15 822 and 210 687 contacts) and on the FCLIB files of tests/data.
#   runs/assembled_sweep/run.sh BEFORE/nscd-solve AFTER/nscd-solve [PACKINGS_DIR]
# PACKINGS_DIR holds fig97_small.h5, fig97_medium.h5 and large_standin_100k.h5 (prepared
# with nscd-sim -cd_preset ... -cd_packing_save); sweeps to a tolerance no solve reaches
# (fixed sweep counts), 3 interleaved repetitions, one rank. The times are PETSc's log
# events NcpSweep (the sweeps alone) and NcpSolve (with the natural-map error of every
# sweep). Writes points.csv here.
set -eu
HERE=$(cd "$(dirname "$0")" && pwd); ROOT=$(cd "$HERE/../.." && pwd)
BEFORE=$1; AFTER=$2; PACK=${3:-/work/packings}
SIM=$ROOT/build/nscd-sim; T=$(mktemp -d)
$SIM -cd_load "$PACK/fig97_small.h5" -cd_steps 1 -cd_export "$T/fig97_small.hdf5" -cd_quiet > /dev/null
$SIM -cd_load "$PACK/fig97_medium.h5" -cd_steps 1 -cd_export "$T/fig97_medium.hdf5" -cd_quiet > /dev/null
$SIM -cd_load "$PACK/large_standin_100k.h5" -cd_steps 1 -cd_export "$T/large_standin_100k.hdf5" -cd_quiet > /dev/null
cp "$ROOT"/tests/data/fclib/fc2d-siconos-problem00071.hdf5 "$ROOT"/tests/data/fclib/fc3d-lmgc90-periobox-60.hdf5 "$T/"
echo "file,binary,rep,contacts,sweeps,t_solve,t_sweep,ns_per_update_sweep,ns_per_update_solve" > "$HERE/points.csv"
for rep in 1 2 3; do
  for f in fig97_small fig97_medium large_standin_100k fc2d-siconos-problem00071 fc3d-lmgc90-periobox-60; do
    case $f in large_standin_100k) S=100;; fig97_medium) S=500;; *) S=3000;; esac
    for b in before after; do
      bin=$BEFORE; [ $b = after ] && bin=$AFTER
      out=$("$bin" -cd_file "$T/$f.hdf5" -cd_solver_type nlgs -cd_tol 1e-30 -cd_max_sweeps $S -log_view 2>&1)
      c=$(echo "$out" | grep -o '"contacts": [0-9]*' | awk '{print $2}'); sw=$(echo "$out" | grep -o '"sweeps": [0-9]*' | awk '{print $2}')
      ts=$(echo "$out" | awk '$1=="NcpSolve"{print $4}'); tw=$(echo "$out" | awk '$1=="NcpSweep"{print $4}')
      echo "$f,$b,$rep,$c,$sw,$ts,$tw,$(/usr/bin/python3 -c "print('%.1f,%.1f'%(1e9*$tw/($sw*$c),1e9*$ts/($sw*$c)))")" >> "$HERE/points.csv"
    done
  done
done
rm -rf "$T"
column -t -s, "$HERE/points.csv"
