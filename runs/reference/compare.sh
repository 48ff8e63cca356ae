#!/bin/bash
# Reference runs for refactors (issue 11): the same runs with two builds, compared bit for bit.
#   runs/reference/compare.sh BEFORE_BUILD_DIR AFTER_BUILD_DIR
# nscd-solve on every tests/data file x 5 solver settings x 1-2 ranks (sweeps, status, error),
# the settings in SOLVERS as "BEFORE args|AFTER args" (the same by default; across the
# solver object of issue 11, where nlgs lost its built-in Anderson mixing:
#   SOLVERS="nlgs|anderson;jacobi|anderson -cd_npc_solver_type jacobi;apgd|apgd;vi|vi;nlgs -cd_anderson 0|nlgs")
# and nscd-sim runs of every scene and solver type whose snapshot datasets must be equal.
A=$1; B=$2; T=$(mktemp -d)
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
D="$(cd "$(dirname "$0")/../.." && pwd)/tests/data/fclib"
n=0; d=0
SOLVERS=${SOLVERS:-"anderson|anderson;anderson -cd_npc_solver_type jacobi|anderson -cd_npc_solver_type jacobi;apgd|apgd;vi|vi;nlgs|nlgs"}
IFS=';' read -ra PAIRS <<< "$SOLVERS"
for f in $D/*.hdf5; do for pair in "${PAIRS[@]}"; do for np in 1 2; do
  sa=${pair%%|*}; sb=${pair#*|}
  a=$(mpiexec -n $np --oversubscribe $A/nscd-solve $f -cd_solver_type $sa -cd_max_sweeps 20000 2>&1 | tail -1 | /usr/bin/python3 -c "import json,sys; d=json.loads(sys.stdin.read()); print(d['sweeps'], d['status'], repr(d['error']))" 2>&1)
  b=$(mpiexec -n $np --oversubscribe $B/nscd-solve $f -cd_solver_type $sb -cd_max_sweeps 20000 2>&1 | tail -1 | /usr/bin/python3 -c "import json,sys; d=json.loads(sys.stdin.read()); print(d['sweeps'], d['status'], repr(d['error']))" 2>&1)
  n=$((n+1)); [ "$a" == "$b" ] || { d=$((d+1)); echo "DIFF $(basename $f) [$sa] vs [$sb] np$np: [$a] vs [$b]"; }
done; done; done
echo "nscd-solve: $n runs, $d differ"
for cfg in "1|-cd_scene shear -cd_n 511 -cd_steps 2000" "2|-cd_scene shear -cd_n 511 -cd_steps 300 -cd_lb_threshold -1" "3|-cd_scene packing -cd_n 400 -cd_steps 20 -cd_partition_type metis" "2|-cd_scene chain -cd_n 64 -cd_steps 5 -cd_solver_type jacobi -cd_lb_by_contacts" "2|-cd_scene lattice -cd_n 400 -cd_steps 3 -cd_solver_type colored -cd_lb_threshold -1" "2|-cd_scene gas -cd_n 800 -cd_steps 30 -cd_solver_type mixed -cd_parallel_fraction 0.2 -cd_lb_threshold -1" "2|-cd_scene piston -cd_n 300 -cd_steps 10 -cd_solver_type apgd -cd_lb_threshold -1" "2|-cd_scene packing -cd_n 300 -cd_steps 10 -cd_mu_roll 0.05 -cd_lb_threshold -1"; do
  np=${cfg%%|*}; args=${cfg#*|}; rm -f $T/A.* $T/B.*
  for X in A B; do dir=${!X}; mpiexec -n $np --oversubscribe $dir/nscd-sim $args -cd_quiet -cd_output $T/$X -cd_summary $T/$X.json > $T/$X.log 2>&1 || echo "run failed: $X $args"; done
  r=$(/usr/bin/python3 - $T/A.h5 $T/B.h5 $T/A.json $T/B.json <<'PY'
import h5py, json, sys, numpy as np
a, b = h5py.File(sys.argv[1]), h5py.File(sys.argv[2])
la, lb = [], []
a.visit(la.append); b.visit(lb.append)
common = [k for k in la if k in lb and isinstance(a[k], h5py.Dataset) and "/restart" not in k]
bad = [k for k in common if not np.array_equal(a[k][()], b[k][()])]
ja, jb = json.load(open(sys.argv[3])), json.load(open(sys.argv[4]))
print("sweeps_total %s vs %s, %d datasets compared, %d differ %s" % (ja["sweeps_total"], jb["sweeps_total"], len(common), len(bad), bad[:3]))
PY
)
  echo "np$np $args: $r"
done
rm -rf $T
