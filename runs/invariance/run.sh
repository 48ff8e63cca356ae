#!/bin/bash
# Physical invariance under parallelisation (thesis 9.5.4, Figs. 9.10-9.11): forces of a
# relaxed static packing computed from scratch on 1 rank (solver seeds 1, 2, 3; fixed
# sweep order) and on 2 and 4 ranks (NP8=1: also 8) with orb and metis; f(phi) and sigma_yy(y) from the JSON summaries.
#   runs/invariance/run.sh [path/to/nscd-sim]     (then: python3 runs/invariance/plot.py [SUFFIX])
# Output: runs/invariance/json$SUFFIX/*.json (relax.json: the relaxation), then plot.py writes
# fphi$SUFFIX.csv, sigma_yy$SUFFIX.csv, distances$SUFFIX.csv and *$SUFFIX.png.
# Environment: N (disks, 2000), SUFFIX (output suffix; "" for N = 2000, else _n$N),
# NP8=1 (also 8 ranks), RELAX_SWEEPS (sweep cap of the relaxation steps, 20000),
# MAX_SWEEPS (sweep cap of the from-scratch solves, 400000), PREP_STEPS (cap on the
# compression steps, -cd_prep_steps, the program's 5000 when unset: too few for 8000 disks,
# whose compression is then cut off with the wall still moving and the bottom loose),
# TOL (natural-map tolerance of the from-scratch solves, 2e-5), WORK (scratch dir, /tmp/inv),
# ONLY=name (one case only).
# 8000 disks (docs/invariance.md; the relaxation is shared when WORK is the same):
#   N=8000 NP8=1 PREP_STEPS=20000 RELAX_SWEEPS=200000 MAX_SWEEPS=2000000 TOL=5e-6 SUFFIX=_n8000 run.sh ...
#   N=8000 NP8=1 PREP_STEPS=20000 RELAX_SWEEPS=200000 MAX_SWEEPS=1000000 TOL=2e-5 SUFFIX=_n8000_tol2e-5 run.sh ...
set -e
here=$(cd "$(dirname "$0")" && pwd)
sim=${1:-$here/../../build-inv/nscd-sim}
N=${N:-2000}
if [ "$N" = 2000 ]; then SUFFIX=${SUFFIX-}; else SUFFIX=${SUFFIX-_n$N}; fi
RELAX_SWEEPS=${RELAX_SWEEPS:-20000}
prep=${PREP_STEPS:+-cd_prep_steps $PREP_STEPS}
MAX_SWEEPS=${MAX_SWEEPS:-400000}
TOL=${TOL:-2e-5}
work=${WORK:-/tmp/inv}
out=$here/json$SUFFIX
mkdir -p "$work" "$out"
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1
# 1. The relaxed packing: compression (printed into relax$N.log), then 25 tight steps
#    (natural-map 1e-6) on one rank.
snap=$work/relax$N
if [ ! -f $snap.h5 ]; then
  $sim -cd_scene packing -cd_packing_prep compress -cd_n $N $prep -cd_prep_monitor -cd_steps 25 -cd_convergence natural -cd_tol 1e-6 -cd_max_sweeps $RELAX_SWEEPS \
       -cd_check_interval 20 -cd_output $snap -cd_summary $work/relax$N.json -cd_quiet > $work/relax$N.log
fi
if [ -f $work/relax$N.json ]; then cp $work/relax$N.json $out/relax.json; cp $work/relax$N.csv $out/relax.csv; grep "prep step" $work/relax$N.log > $out/relax_prep.txt || true; fi
# 2. Forces from scratch (set ONLY=name to rerun one case). Blocked sweep order with 64 contacts per block (the seed orders
#    the blocks); tolerance 2e-5 by default (1e-6 is out of reach from scratch, see docs/invariance.md).
common="-cd_scene packing -cd_n $N -cd_load $snap.h5 -cd_from_scratch -cd_steps 1 -cd_convergence natural -cd_tol $TOL
        -cd_max_sweeps $MAX_SWEEPS -cd_check_interval 20 -cd_nlgs_order blocked -cd_block_size 64
        -cd_steady_fraction 0 -cd_measure_every 1 -cd_stripe_dy 1 -cd_quiet"
run() { # name np extra...
  local name=$1 np=$2; shift 2
  if [ -n "$ONLY" ] && [ "$ONLY" != "$name" ]; then return; fi
  echo "== $name"
  /usr/bin/time -f "$name %e s wall %U s user" mpiexec -n $np $sim $common -cd_summary $out/$name.json "$@" > $work/$name$SUFFIX.log
}
for s in 1 2 3; do run np1_seed$s 1 -cd_solver_seed $s; done
# Another one-rank path: the fixed (storage) order instead of blocks in random order.
run np1_fixed 1 -cd_nlgs_order fixed
for np in 2 4; do
  for t in orb metis; do run np${np}_$t $np -cd_partition_type $t -cd_solver_seed 1; done
done
if [ -n "$NP8" ]; then for t in orb metis; do run np8_$t 8 -cd_partition_type $t -cd_solver_seed 1; done; fi
