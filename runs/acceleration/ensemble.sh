#!/usr/bin/env bash
# Issue 14 part 2: how much the race costs on stalled 2D packings, over an ensemble. The
# first step of 12 packings of 100 disks (nscd-sim -cd_scene packing -cd_seed 1..12,
# exported as run.sh's packing100), each solved to 1e-8 (at most 10^5 sweeps) by plain nlgs
# and by anderson with the default stagnation window / race length (max(100, 25 m) = 500)
# and with shorter ones, on 1 and 2 ranks; one solve each. Writes ensemble.csv here and
# prints the time ratios anderson / plain (median and worst over the 24 solves).
#
#   runs/acceleration/ensemble.sh            (about 3 min)
set -u
cd "$(dirname "$0")"
ROOT=$(cd ../.. && pwd)
B=${B:-$ROOT/build}
WORK=${WORK:-/tmp/nscd_acc}
N=${N:-12}
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
mkdir -p "$WORK"
CONFIGS=("plain|nlgs|" "default|anderson|" "w100|anderson|-cd_anderson_window 100" "w100r500|anderson|-cd_anderson_window 100 -cd_anderson_race 500")
echo "seed,config,ranks,contacts,sweeps,status,error,time,races,off_sweep" > ensemble.csv
for seed in $(seq 1 "$N"); do
  f=$WORK/p100_s$seed.hdf5
  [ -s "$f" ] || "$B/nscd-sim" -cd_scene packing -cd_n 100 -cd_seed "$seed" -cd_dt 0.02 -cd_steps 1 -cd_convergence natural \
    -cd_tol 1e-6 -cd_max_sweeps 400000 -cd_quiet -cd_export "$f" > /dev/null 2>&1 || echo "export seed $seed failed"
  for np in 1 2; do for c in "${CONFIGS[@]}"; do
    IFS='|' read -r name solver extra <<< "$c"
    # shellcheck disable=SC2086
    mpiexec -n "$np" --oversubscribe "$B/nscd-solve" "$f" -cd_solver_type "$solver" -cd_tol 1e-8 -cd_max_sweeps 100000 $extra 2>/dev/null | tail -1 |
      /usr/bin/python3 -c "
import json, sys
d = json.loads(sys.stdin.read())
print('$seed,$name,$np,%d,%d,%s,%.3e,%.4f,%s,%s' % (d['contacts'], d['sweeps'], d['status'], d['error'], d['time'], d.get('anderson_races', ''), d.get('anderson_off_sweep', '')))" >> ensemble.csv \
      || echo "$seed,$name,$np,,,failed,,,," >> ensemble.csv
  done; done
done
/usr/bin/python3 - <<'PY'
import csv, statistics as st
rows = list(csv.DictReader(open("ensemble.csv")))
t = {(r["seed"], r["ranks"], r["config"]): r for r in rows if r["status"] != "failed"}
for cfg in ("default", "w100", "w100r500"):
    rat, flips = [], 0
    for (seed, np_, c), r in t.items():
        if c != cfg or (seed, np_, "plain") not in t:
            continue
        p = t[(seed, np_, "plain")]
        rat.append(float(r["time"]) / float(p["time"]))
        flips += (r["status"] == "converged") != (p["status"] == "converged")
    rat.sort()
    print("%-9s anderson / plain time over %d solves: median %.2f, worst %.2f, best %.2f; converged-or-not differs from plain in %d" %
          (cfg, len(rat), st.median(rat), rat[-1], rat[0], flips))
PY
