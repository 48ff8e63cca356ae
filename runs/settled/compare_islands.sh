#!/bin/bash
# The configurations -cd_islands auto (the new default) changes: dilute scenes with nlgs, against /work/prev.
A=${1:-/work/prev/build}; B=${2:-build}; T=$(mktemp -d)
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
for cfg in "1|-cd_scene gas -cd_n 800 -cd_steps 30" "2|-cd_scene gas -cd_n 800 -cd_steps 30 -cd_lb_threshold -1" "1|-cd_scene piston -cd_n 300 -cd_steps 10" "2|-cd_scene piston -cd_n 300 -cd_steps 10 -cd_lb_threshold -1" "1|-cd_scene gas -cd_n 800 -cd_steps 30 -cd_islands off" "1|-cd_scene piston -cd_n 300 -cd_steps 10 -cd_islands off"; do
  np=${cfg%%|*}; args=${cfg#*|}; rm -f $T/A.* $T/B.*
  argsA=${args/ -cd_islands off/}
  mpiexec -n $np --oversubscribe $A/nscd-sim $argsA -cd_quiet -cd_output $T/A -cd_summary $T/A.json > $T/A.log 2>&1 || echo "run failed: A $args"
  mpiexec -n $np --oversubscribe $B/nscd-sim $args -cd_quiet -cd_output $T/B -cd_summary $T/B.json > $T/B.log 2>&1 || echo "run failed: B $args"
  r=$(/usr/bin/python3 - $T/A.h5 $T/B.h5 $T/A.json $T/B.json <<'PY'
import h5py, json, sys, numpy as np
a, b = h5py.File(sys.argv[1]), h5py.File(sys.argv[2])
la, lb = [], []
a.visit(la.append); b.visit(lb.append)
common = [k for k in la if k in lb and isinstance(a[k], h5py.Dataset) and "/restart" not in k]
bad = [k for k in common if not np.array_equal(a[k][()], b[k][()])]
ja, jb = json.load(open(sys.argv[3])), json.load(open(sys.argv[4]))
print("sweeps_total %s vs %s, contact_updates %.0f vs %.0f, islands on %s, max error %.1e vs %.1e, %d datasets compared, %d differ %s" % (ja["sweeps_total"], jb["sweeps_total"], ja["contact_updates"], jb["contact_updates"], jb["islands"]["solves_on"], ja["error_last"], jb["error_last"], len(common), len(bad), bad[:2]))
PY
)
  echo "np$np $args: $r"
done
rm -rf $T
