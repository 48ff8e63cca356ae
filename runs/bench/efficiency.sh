#!/usr/bin/env bash
# Speedup and efficiency of the force calculation and of whole steps on 1 and 2 ranks
# (this machine has 2 cores: real speedups only up to 2). Writes efficiency_np1.csv,
# efficiency_np2.csv (the minimum over the runs), efficiency_pairs.csv (every run) and
# efficiency.md here. About 6 minutes with the defaults; run it on a quiet machine.
#
# The runs are paired: repetition r runs 1 rank, then 2 ranks, back to back, so a slow
# period of the (shared, virtual) machine hits both members of a pair. Single runs of
# one configuration vary by up to 15% here; the table gives the efficiency of the
# minimum times and the median and range of the per-pair efficiencies. EXTRA: further
# nscd-bench options for every run (e.g. EXTRA="-cd_nlgs_kernel branch").
set -euo pipefail
cd "$(dirname "$0")"
B=${B:-../../build}
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
SIZES=${SIZES:-10000,100000,1000000}
# The compressed 2000-disk base packing is built once and cached here (both runs tile it).
BASE=${BASE:-/tmp/nscd-bench-base2000}
REPS=${REPS:-5}
for r in $(seq 1 $REPS); do
  for np in 1 2; do
    mpiexec -n $np --bind-to core "$B/nscd-bench" -cd_n 2000 -cd_bench_sizes "$SIZES" -cd_bench_orders blocked \
      -cd_bench_sweeps 50 -cd_bench_steps ${STEPS:-21} -cd_partition_type orb -cd_bench_base "$BASE" \
      -cd_bench_csv efficiency_np${np}_rep$r.csv ${EXTRA:-} > /dev/null
  done
done
/usr/bin/python3 - $REPS <<'PY'
import csv, statistics, sys
reps = int(sys.argv[1])
runs = {np_: [list(csv.DictReader(open("efficiency_np%d_rep%d.csv" % (np_, r)))) for r in range(1, reps + 1)] for np_ in (1, 2)}
best = {}
for np_ in (1, 2):
    out = []
    for i, row in enumerate(runs[np_][0]):
        b = dict(row)
        for c in ("seconds", "seconds_min", "ns_per_contact_update", "t_force", "t_step"):
            b[c] = "%.4f" % min(float(r[i][c]) for r in runs[np_])
        out.append(b)
    w = csv.DictWriter(open("efficiency_np%d.csv" % np_, "w", newline=""), fieldnames=list(runs[np_][0][0].keys()))
    w.writeheader()
    w.writerows(out)
    best[np_] = {r["disks"]: r for r in out}
pairs = []
for r in range(reps):
    for i, a in enumerate(runs[1][r]):
        b = runs[2][r][i]
        pairs.append({"rep": r + 1, "disks": a["disks"],
                      "force_1": a["t_force"], "force_2": b["t_force"], "step_1": a["t_step"], "step_2": b["t_step"],
                      "eff_force": "%.3f" % (float(a["t_force"]) / (2 * float(b["t_force"]))),
                      "eff_step": "%.3f" % (float(a["t_step"]) / (2 * float(b["t_step"]))),
                      "sweep_imbalance_2": "%.3f" % (float(b["seconds"]) / float(b["seconds_min"]))})
w = csv.DictWriter(open("efficiency_pairs.csv", "w", newline=""), fieldnames=list(pairs[0].keys()))
w.writeheader()
w.writerows(pairs)
a, b = best[1], best[2]
out = ["| disks | contacts | p (2 ranks) | sweeps 1 rank [s] | sweeps 2 ranks [s] | force 1 [s] | force 2 [s] | efficiency force (min times) | step 1 [s] | step 2 [s] | efficiency step (min times) | per-pair step efficiency: median (range) | sweep imbalance, 2 ranks |",
       "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
for k in a:
    if k not in b: continue
    f1, f2 = float(a[k]["t_force"]), float(b[k]["t_force"])
    s1, s2 = float(a[k]["t_step"]), float(b[k]["t_step"])
    e = [float(p["eff_step"]) for p in pairs if p["disks"] == k]
    im = [float(p["sweep_imbalance_2"]) for p in pairs if p["disks"] == k]
    out.append("| %s | %s | %.4f | %.4f | %.4f | %.4f | %.4f | %.0f%% | %.4f | %.4f | %.0f%% | %.0f%% (%.0f-%.0f%%) | %.2f |" % (
        k, a[k]["contacts"], float(b[k]["boundary_fraction"]), float(a[k]["seconds"]), float(b[k]["seconds"]), f1, f2,
        50 * f1 / f2, s1, s2, 50 * s1 / s2, 100 * statistics.median(e), 100 * min(e), 100 * max(e), statistics.median(im)))
open("efficiency.md", "w").write("\n".join(out) + "\n")
print("\n".join(out))
PY
rm -f efficiency_np1_rep*.csv efficiency_np2_rep*.csv
