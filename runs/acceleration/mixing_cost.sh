#!/usr/bin/env bash
# Issue 14 part 2, session 10: the cost of anderson's mixing step, before and after its
# sums were put side by side (one pass over the unknowns for the 2 m sums of the Gram row,
# x = g - dG gamma column by column). anderson (nscd-solve's default) and plain nlgs on
# every file run.sh solves (tests/data/fclib and WORK's exports; run run.sh once first),
# 1 and 2 ranks, to 1e-8, at most 10^5 sweeps, each REPS times (default 3) with the two
# builds back to back, the fastest kept. Writes mixing_cost.csv and prints the table.
#
#   BEFORE=/path/to/old/nscd-solve runs/acceleration/mixing_cost.sh
# PAUSE=<binary path>: SIGSTOP that path's processes meanwhile (the rheology study).
set -u
cd "$(dirname "$0")"
ROOT=$(cd ../.. && pwd)
AFTER=${AFTER:-$ROOT/build/nscd-solve}
BEFORE=${BEFORE:?set BEFORE to the earlier build of nscd-solve}
WORK=${WORK:-/tmp/nscd_acc}
REPS=${REPS:-3}
OUT=${OUT:-mixing_cost.csv}
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
# (every second: a driver may start new processes of that path meanwhile)
if [ -n "${PAUSE:-}" ]; then
  ( while :; do pkill -STOP -f "$PAUSE" || true; sleep 1; done ) &
  PAUSER=$!
  trap 'kill $PAUSER 2>/dev/null; pkill -CONT -f "$PAUSE" || true' EXIT
fi
echo "file,ranks,config,sweeps,status,error,time,time_sweeps" > "$OUT"
for f in "$ROOT"/tests/data/fclib/*.hdf5 "$WORK"/*.hdf5; do for np in 1 2; do
  for rep in $(seq "$REPS"); do for c in "plain|$AFTER|nlgs" "before|$BEFORE|anderson" "after|$AFTER|anderson"; do
    IFS='|' read -r name bin solver <<< "$c"
    mpiexec -n "$np" --oversubscribe "$bin" "$f" -cd_solver_type "$solver" -cd_tol 1e-8 -cd_max_sweeps 100000 2>/dev/null | tail -1 |
      /usr/bin/python3 -c "
import json, sys
d = json.loads(sys.stdin.read()); print('$(basename "$f" .hdf5),$np,$name,%d,%s,%.3e,%.5f,%.5f' % (d['sweeps'], d['status'], d['error'], d['time'], d['time_sweeps']))" >> "$OUT" \
      || echo "$(basename "$f" .hdf5),$np,$name,,failed,,," >> "$OUT"
  done; done
done; done
/usr/bin/python3 - "$OUT" <<'PY'
import csv, statistics as st, sys
rows = [r for r in csv.DictReader(open(sys.argv[1])) if r["status"] != "failed"]
d = {}
for r in rows:
    k = (r["file"], r["ranks"], r["config"])
    if k not in d or float(r["time"]) < float(d[k]["time"]):
        d[k] = r
print("| file | ranks | plain nlgs: sweeps, time s | anderson before: sweeps, time / plain | after: sweeps, time / plain | after / before |")
print("| --- | --- | --- | --- | --- | --- |")
rb, ra, rab = [], [], []
for f, np_ in sorted(set((r["file"], r["ranks"]) for r in rows)):
    p, b, a = (d.get((f, np_, c)) for c in ("plain", "before", "after"))
    if not (p and b and a):
        continue
    tp, tb, ta = (max(float(x["time"]), 1e-4) for x in (p, b, a))
    cap = lambda x: "" if x["status"] == "converged" else " (cap)"
    print("| %s | %s | %s%s, %.4f | %s%s, %.2fx | %s%s, %.2fx | %.2fx |" % (f, np_, p["sweeps"], cap(p), tp, b["sweeps"], cap(b), tb / tp,
                                                                  a["sweeps"], cap(a), ta / tp, ta / tb))
    if tp >= 1e-3:   # the timer's resolution: solves under a millisecond left out of the summary
        rb.append(tb / tp); ra.append(ta / tp); rab.append(ta / tb)
for lab, r in (("before / plain", rb), ("after / plain", ra), ("after / before", rab)):
    print("%s (solves of plain >= 1 ms, %d): median %.2fx, worst %.2fx, best %.2fx, above 1.3x: %d" % (lab, len(r), st.median(r), max(r), min(r), sum(x > 1.3 for x in r)))
PY
