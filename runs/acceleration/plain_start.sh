#!/usr/bin/env bash
# Issue 14 part 2, session 9: anderson with its first N sweeps plain (-cd_anderson_plain_start)
# against plain nlgs and the default anderson, on every file run.sh solves (tests/data/fclib
# and the problems it exports to WORK; run run.sh once first), 1 and 2 ranks, to 1e-8, at
# most 10^5 sweeps, each configuration twice (the faster run kept). Writes plain_start.csv
# and prints per file sweeps, status and time against plain nlgs, with the median and the
# worst ratio per configuration.
#
#   runs/acceleration/plain_start.sh       # ~4 min on 2 idle cores; N=500 by default
set -u
cd "$(dirname "$0")"
ROOT=$(cd ../.. && pwd)
B=${B:-$ROOT/build/nscd-solve}
WORK=${WORK:-/tmp/nscd_acc}
N=${N:-500}
OUT=${OUT:-plain_start.csv}
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
echo "file,ranks,config,sweeps,status,error,time" > "$OUT"
for f in "$ROOT"/tests/data/fclib/*.hdf5 "$WORK"/*.hdf5; do for np in 1 2; do
  for rep in 1 2; do for c in "plain|nlgs|" "default|anderson|" "ps$N|anderson|-cd_anderson_plain_start $N"; do
    IFS='|' read -r name solver extra <<< "$c"
    # shellcheck disable=SC2086
    mpiexec -n "$np" --oversubscribe "$B" "$f" -cd_solver_type "$solver" -cd_tol 1e-8 -cd_max_sweeps 100000 $extra 2>/dev/null | tail -1 |
      /usr/bin/python3 -c "
import json, sys
d = json.loads(sys.stdin.read()); print('$(basename "$f" .hdf5),$np,$name,%d,%s,%.3e,%.4f' % (d['sweeps'], d['status'], d['error'], d['time']))" >> "$OUT" \
      || echo "$(basename "$f" .hdf5),$np,$name,,failed,," >> "$OUT"
  done; done
done; done
/usr/bin/python3 - "$OUT" "ps$N" <<'PY'
import csv, statistics as st, sys
rows = list(csv.DictReader(open(sys.argv[1])))
d = {}
for r in rows:
    if r["status"] == "failed":
        continue
    k = (r["file"], r["ranks"], r["config"])
    if k not in d or float(r["time"]) < float(d[k]["time"]):
        d[k] = r
cfgs = ["default", sys.argv[2]]
rat = {c: [] for c in cfgs}
print("| file | ranks | plain nlgs: sweeps, time s | " + " | ".join("%s: sweeps, time / plain" % c for c in cfgs) + " |")
print("| --- | --- | --- | " + " | ".join("---" for c in cfgs) + " |")
for f, np_ in sorted(set((r["file"], r["ranks"]) for r in rows)):
    p = d.get((f, np_, "plain"))
    if not p:
        continue
    cells = []
    for c in cfgs:
        a = d[(f, np_, c)]
        r = float(a["time"]) / max(float(p["time"]), 1e-4)
        rat[c].append(r)
        cells.append("%s%s, %.2fx" % (a["sweeps"], "" if a["status"] == "converged" else " (cap)", r))
    print("| %s | %s | %s%s, %.4f | %s |" % (f, np_, p["sweeps"], "" if p["status"] == "converged" else " (cap)", float(p["time"]), " | ".join(cells)))
for c in cfgs:
    print("%s: median %.2fx, worst %.2fx, above 1.3x: %d of %d" % (c, st.median(rat[c]), max(rat[c]), sum(x > 1.3 for x in rat[c]), len(rat[c])))
PY
