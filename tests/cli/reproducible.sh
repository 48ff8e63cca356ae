#!/usr/bin/env bash
# Determinism (issue 10): the same options on the same rank count give bitwise the same
# run (every dataset of every snapshot, the sweep counts) on 1 rank, and on 2 ranks with
# the deterministic settings (orb balanced on contact counts or not at all, metis). The
# default time-based orb balancing is not reproducible, and the summary says so.
set -u
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
B=${1:?build dir}
SIM="$B/nscd-sim"
PY=/usr/bin/python3
T=$(mktemp -d)
fail=0
RUN="-cd_scene shear -cd_n 150 -cd_steps 40 -cd_output_every 10 -cd_quiet -cd_lb_interval 5"
# Both particles and contacts stay in this run's order; the comparison is bitwise (==).
same() {  # same NAME A.h5 B.h5 A.json B.json
  $PY - "$@" <<'PY'
import h5py, json, sys
import numpy as np
name, a, b, ja, jb = sys.argv[1:]
fa, fb = h5py.File(a, "r"), h5py.File(b, "r")
na, nb = [], []
fa.visit(na.append); fb.visit(nb.append)
if na != nb: print(f"FAIL: {name}: the files hold other datasets"); sys.exit(1)
nd = 0
for k in na:
    if isinstance(fa[k], h5py.Dataset):
        x, y = fa[k][()], fb[k][()]
        if x.shape != y.shape or not np.array_equal(x, y, equal_nan=x.dtype.kind == "f"):
            print(f"FAIL: {name}: {k} differs"); sys.exit(1)
        nd += 1
da, db = json.load(open(ja)), json.load(open(jb))
for key in ["sweeps_total", "steps", "contacts", "error_last"]:
    if da[key] != db[key]: print(f"FAIL: {name}: {key} {da[key]} vs {db[key]}"); sys.exit(1)
if not da["reproducible"]: print(f"FAIL: {name}: the summary says the run is not reproducible"); sys.exit(1)
print(f"ok: {name}: two runs bitwise equal ({nd} datasets, sweeps_total {da['sweeps_total']})")
PY
}
case_run() {  # case_run NAME NP options...
  local name=$1 np=$2; shift 2
  for k in 1 2; do
    mpiexec -n "$np" --oversubscribe "$SIM" $RUN "$@" -cd_output "$T/$name.$k" -cd_summary "$T/$name.$k.json" > "$T/$name.$k.log" 2>&1 \
      || { echo "FAIL: $name run $k"; tail -3 "$T/$name.$k.log"; fail=1; return; }
  done
  same "$name" "$T/$name.1.h5" "$T/$name.2.h5" "$T/$name.1.json" "$T/$name.2.json" || fail=1
}
case_run one_rank 1
case_run orb_by_contacts 2 -cd_lb_by_contacts -cd_lb_threshold 0.01
case_run orb_no_balance 2 -cd_lb_threshold -1
case_run metis 2 -cd_partition_type metis
case_run orb_by_contacts_np3 3 -cd_lb_by_contacts -cd_lb_threshold 0.01
# The default (orb balanced on measured times) says it is not reproducible.
mpiexec -n 2 --oversubscribe "$SIM" $RUN -cd_summary "$T/default.json" > /dev/null 2>&1 || { echo "FAIL: default run"; fail=1; }
$PY -c "import json,sys; d=json.load(open(sys.argv[1])); sys.exit(0 if d['reproducible'] is False else 1)" "$T/default.json" \
  && echo "ok: the default 2-rank run (time-based balancing) reports reproducible: false" || { echo "FAIL: default run's reproducible field"; fail=1; }
rm -rf "$T"
exit $fail
