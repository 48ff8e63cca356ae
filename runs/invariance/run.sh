#!/bin/bash
# Physical invariance under parallelisation (thesis 9.5.4, Figs. 9.10-9.11): forces of a
# relaxed static packing computed from scratch on 1 rank (solver seeds 1, 2, 3; fixed
# sweep order) and on
# 2 and 4 ranks (orb, metis); f(phi) and sigma_yy(y) from the JSON summaries.
#   runs/invariance/run.sh [path/to/nscd-sim]     (then: python3 runs/invariance/plot.py)
# Output: runs/invariance/json/*.json, fphi.csv, sigma_yy.csv (plot.py), *.png (plot.py).
set -e
here=$(cd "$(dirname "$0")" && pwd)
sim=${1:-$here/../../build-inv/nscd-sim}
N=${N:-2000}
work=${WORK:-/tmp/inv}
mkdir -p "$work" "$here/json"
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1
# 1. The relaxed packing: compression, then 25 tight steps (natural-map 1e-6) on one rank.
snap=$work/relax$N
if [ ! -f $snap.h5 ]; then
  $sim -cd_scene packing -cd_n $N -cd_steps 25 -cd_convergence natural -cd_tol 1e-6 -cd_max_sweeps 20000 \
       -cd_check_interval 20 -cd_output $snap -cd_quiet > $work/relax$N.log
fi
# 2. Forces from scratch (set ONLY=name to rerun one case). Blocked sweep order with 64 contacts per block (the seed orders
#    the blocks); tolerance 2e-5 (1e-6 is out of reach from scratch, see docs/invariance.md).
common="-cd_scene packing -cd_n $N -cd_load $snap.h5 -cd_from_scratch -cd_steps 1 -cd_convergence natural -cd_tol 2e-5
        -cd_max_sweeps 400000 -cd_check_interval 20 -cd_nlgs_order blocked -cd_block_size 64
        -cd_steady_fraction 0 -cd_measure_every 1 -cd_stripe_dy 1 -cd_quiet"
run() { # name np extra...
  local name=$1 np=$2; shift 2
  if [ -n "$ONLY" ] && [ "$ONLY" != "$name" ]; then return; fi
  echo "== $name"
  /usr/bin/time -f "$name %e s wall %U s user" timeout 120 mpiexec -n $np $sim $common -cd_summary $here/json/$name.json "$@" > $work/$name.log
}
for s in 1 2 3; do run np1_seed$s 1 -cd_solver_seed $s; done
# Another one-rank path: the fixed (storage) order instead of blocks in random order.
run np1_fixed 1 -cd_nlgs_order fixed
for np in 2 4; do
  for t in orb metis; do run np${np}_$t $np -cd_partition_type $t -cd_solver_seed 1; done
done
if [ -n "$NP8" ]; then for t in orb metis; do run np8_$t 8 -cd_partition_type $t -cd_solver_seed 1; done; fi
