#!/usr/bin/env bash
# Settled rows (-cd_settled, docs/architecture.md "Settled rows"):
#  * bad values are rejected;
#  * with settled rows skipped, every step of a packing, the lattice, the chain and the
#    shear cell that converges without skipping converges with it, at the tolerance (the
#    final error over every row, per step in the CSV), on 1 and 2 ranks, the packing also
#    on 3 ranks (oversubscribed); rows are skipped in the packing and the shear cell;
#    without the option nothing is skipped;
#  * the converged impulses with and without skipping agree to the tolerance's precision on
#    the chain, a frictionless lattice and a frictionless packing, on 1 and 2 ranks.
set -u
. "$(dirname "$0")/../support/cli_common.sh"
expect_fail "settled_sweeps must lie in" -cd_scene chain -cd_n 16 -cd_settled -cd_settled_sweeps 300
expect_fail "settled_period must be" -cd_scene chain -cd_n 16 -cd_settled -cd_settled_period 0
expect_fail "settled_rtol .* must be" -cd_scene chain -cd_n 16 -cd_settled -cd_settled_rtol -1

# Every step with skipping on ends as without it: the steps that converge without skipping
# converge with it, at the tolerance (the final error over every row, per step in the CSV),
# and a step that stops at the sweep cap (the shear cell's first step stalls near 2e-3
# with or without skipping) ends no worse than 1.1x the plain solve's error. Rows are
# skipped in the packing and the shear cell.
runs=("packing|1|-cd_scene packing -cd_n 400 -cd_steps 3 -cd_max_sweeps 100000" "packing|2|-cd_scene packing -cd_n 400 -cd_steps 3 -cd_max_sweeps 100000"
      "packing|3|-cd_scene packing -cd_n 400 -cd_steps 3 -cd_max_sweeps 100000"
      "lattice|1|-cd_scene lattice -cd_n 400 -cd_steps 5 -cd_max_sweeps 100000" "lattice|2|-cd_scene lattice -cd_n 400 -cd_steps 5 -cd_max_sweeps 100000"
      "chain|1|-cd_scene chain -cd_n 64 -cd_steps 5 -cd_max_sweeps 100000" "chain|2|-cd_scene chain -cd_n 64 -cd_steps 5 -cd_max_sweeps 100000"
      "shear|1|-cd_scene shear -cd_n 511 -cd_steps 10 -cd_max_sweeps 2000" "shear|2|-cd_scene shear -cd_n 511 -cd_steps 10 -cd_max_sweeps 2000")
for cfg in "${runs[@]}"; do
  name=${cfg%%|*}; rest=${cfg#*|}; np=${rest%%|*}; args=${rest#*|}
  for mode in on off; do
    flag=""; [ $mode = on ] && flag="-cd_settled"
    mpiexec -n $np --oversubscribe "$SIM" $args $flag -cd_csv "$T/${name}_${np}_$mode.csv" -cd_summary "$T/${name}_${np}_$mode.json" -cd_quiet > "$T/run.log" 2>&1 \
      || { echo "FAIL: $name on $np ranks, settled $mode"; tail -5 "$T/run.log"; fail=1; }
  done
done
/usr/bin/python3 - "$T" "${runs[@]}" <<'PY' || fail=1
import csv, json, sys
T = sys.argv[1]
bad = 0
for cfg in sys.argv[2:]:
    name, np_, _ = cfg.split("|", 2)
    try:
        d = {m: json.load(open("%s/%s_%s_%s.json" % (T, name, np_, m))) for m in ("on", "off")}
        steps = {m: list(csv.DictReader(open("%s/%s_%s_%s.csv" % (T, name, np_, m)))) for m in ("on", "off")}
    except Exception as e:
        print("FAIL: %s on %s ranks: %s" % (name, np_, e)); bad = 1; continue
    on, off = steps["on"], steps["off"]
    st = d["on"]["settled"]
    ok = st["on"] and st["solves_on"] == d["on"]["steps"] and not d["off"]["settled"]["on"] and d["off"]["settled"]["row_updates_skipped"] == 0
    ok = ok and len(on) == len(off) == d["on"]["steps"]
    capped = 0
    for a, b in zip(on, off):
        ea, eb = float(a["error"]), float(b["error"])
        if b["status"] == "0": ok = ok and a["status"] == "0" and ea <= 1e-4
        else: capped += 1; ok = ok and ea <= 1.1 * eb
    if name in ("packing", "shear"): ok = ok and st["skipped_fraction"] > 0.05
    print(("ok" if ok else "FAIL") + ": %s on %s rank(s) with -cd_settled: max error of the converged steps %.2e (tol 1e-4), %d steps (%d capped in both), skipped %.0f of %.0f row updates (%.2f)"
          % (name, np_, max([float(a["error"]) for a, b in zip(on, off) if b["status"] == "0"] or [0]), len(on), capped, st["row_updates_skipped"], d["on"]["islands"]["row_updates_full"], st["skipped_fraction"]))
    bad |= not ok
sys.exit(1 if bad else 0)
PY

# The same converged impulses with and without skipping: both answers at the tolerance tol,
# the impulses within 100 tol of each other, or within twice the distance of the plain
# solver's answers for two sweep orders (random and blocked) at that tolerance (the
# 400-disk packing: its impulses are fixed by the error only to ~2e-4 at tol 1e-6, the
# plain solver's orders end 1.9e-4 to 2.3e-4 apart). No time-based load balancing
# (-cd_lb_threshold -1), so the 2-rank runs are reproducible. The lattice and the packing frictionless
# (mu = 0): with friction their impulses are statically indeterminate, not fixed by the
# error (the plain solver's frictional lattice on 1 and 2 ranks ends 1.5% apart at tol
# 1e-8, the packing's fixed and random orders 28% apart at 1e-5; docs/performance.md).
for cfg in "chain|1|1e-8|-cd_scene chain -cd_n 64 -cd_steps 3" "chain|2|1e-8|-cd_scene chain -cd_n 64 -cd_steps 3" \
           "lattice|1|1e-8|-cd_scene lattice -cd_n 400 -cd_steps 3 -cd_mu 0 -cd_mu_wall 0" "lattice|2|1e-8|-cd_scene lattice -cd_n 400 -cd_steps 3 -cd_mu 0 -cd_mu_wall 0" \
           "packing|1|1e-6|-cd_scene packing -cd_n 400 -cd_steps 3 -cd_mu 0 -cd_mu_wall 0" \
           "packing|2|1e-6|-cd_scene packing -cd_n 400 -cd_steps 3 -cd_mu 0 -cd_mu_wall 0"; do
  name=${cfg%%|*}; rest=${cfg#*|}; np=${rest%%|*}; rest=${rest#*|}; tol=${rest%%|*}; args=${rest#*|}
  for mode in on off ref; do
    flag=""; [ $mode = on ] && flag="-cd_settled"; [ $mode = ref ] && flag="-cd_nlgs_order random"
    mpiexec -n $np --oversubscribe "$SIM" $args -cd_tol $tol -cd_max_sweeps 200000 -cd_lb_threshold -1 $flag -cd_output "$T/eq_${name}_${np}_$mode" -cd_summary "$T/eq_${name}_${np}_$mode.json" -cd_quiet > /dev/null 2>&1 \
      || { echo "FAIL: $name on $np ranks, settled $mode"; fail=1; }
  done
  /usr/bin/python3 - "$T/eq_${name}_${np}_on" "$T/eq_${name}_${np}_off" "$name on $np rank(s)" $tol "$T/eq_${name}_${np}_ref" <<'PY' || fail=1
import h5py, json, sys
import numpy as np
def last(path):
    f = h5py.File(path + ".h5", "r"); g = f["snapshots"][sorted(f["snapshots"].keys())[-1]]["contacts"]
    return {int(k): (a, b) for k, a, b in zip(g["key"][()], g["rn"][()], g["rt"][()])}, json.load(open(path + ".json"))
a, ja = last(sys.argv[1]); b, jb = last(sys.argv[2]); c, jc = last(sys.argv[5])
keys = sorted(set(a) | set(b))
def rel(x, y):
    rx = np.array([x.get(k, (0, 0)) for k in keys]); ry = np.array([y.get(k, (0, 0)) for k in keys])
    return np.linalg.norm(rx - ry) / max(np.linalg.norm(ry), 1e-300)
r, r_ref = rel(a, b), rel(c, b)
tol = float(sys.argv[4])
# The plain solver's own spread (random instead of blocked order, the same tolerance) is the
# precision the tolerance fixes the impulses to: ill-conditioned problems (the packing) have
# a larger spread than 100 tol.
ok = (ja["settled"]["solves_on"] > 0 and jb["settled"]["solves_on"] == 0 and ja["error_last"] <= tol and jb["error_last"] <= tol and jc["error_last"] <= tol
      and ja["status_last"] == "converged" and jb["status_last"] == "converged" and set(a) == set(b) and r < max(100 * tol, 2 * r_ref))
print(("ok" if ok else "FAIL") + ": %s: impulses with and without skipping, |R_on - R_off| / |R_off| = %.2e (100 tol %.0e; the plain solver's random against blocked order %.2e; %d contacts, errors %.1e / %.1e, sweeps %d / %d, row updates %.0f / %.0f)"
      % (sys.argv[3], r, 100 * tol, r_ref, len(keys), ja["error_last"], jb["error_last"], ja["sweeps_total"], jb["sweeps_total"], ja["contact_updates"], jb["contact_updates"]))
sys.exit(0 if ok else 1)
PY
done
rm -rf "$T"
exit $fail
