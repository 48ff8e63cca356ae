#!/usr/bin/env bash
# Islands of the contact graph (-cd_islands, docs/architecture.md "Islands"):
#  * bad values are rejected;
#  * the scene clusters (lines of 1, 2, 3, 5, 8, 13, 21 touching disks) has exactly the
#    islands its layout gives, on 1, 2, 3 and 4 ranks (orb, and metis on 2), with islands
#    cut by the ranks merged (spanning_ranks > 0 on 2 and 4 ranks with orb; no time-based
#    load balancing, which on a loaded machine could move the cut off every cluster);
#  * with islands on, every step of a gas and of the clusters ends converged at the
#    tolerance (the final error over every row, per step in the CSV), on 1 and 2 ranks;
#  * the gas (-cd_islands on) has the same number of islands on 1 and 2 ranks, and
#    islands skip rows there; off skips none; auto leaves them unbuilt on this gas, whose
#    solves converge in fewer plain sweeps than auto's threshold (20), and runs bitwise as
#    off; on the clusters (solves of hundreds of sweeps) auto takes them;
#  * the converged impulses with and without islands agree to the tolerance's precision on
#    the chain, the lattice and a packing (on forced: each is one island).
set -u
. "$(dirname "$0")/../support/cli_common.sh"
expect_fail "islands" -cd_scene clusters -cd_n 60 -cd_islands maybe
expect_fail "islands on: islands run with the natural-map test" -cd_scene clusters -cd_n 60 -cd_islands on -cd_convergence local

N=530  # 10 cycles of 1+2+3+5+8+13+21 disks
for cfg in "1|orb" "2|orb" "3|orb" "4|orb" "2|metis"; do
  np=${cfg%%|*}; part=${cfg#*|}
  mpiexec -n $np --oversubscribe "$SIM" -cd_scene clusters -cd_n $N -cd_steps 3 -cd_islands on -cd_partition_type $part -cd_lb_threshold -1 \
    -cd_csv "$T/cl_${np}_$part.csv" -cd_summary "$T/cl_${np}_$part.json" -cd_quiet > "$T/cl.log" 2>&1 \
    || { echo "FAIL: clusters on $np ranks ($part)"; tail -5 "$T/cl.log"; fail=1; }
done
/usr/bin/python3 - "$T" $N <<'PY' || fail=1
import csv, json, sys
T, N = sys.argv[1], int(sys.argv[2])
cyc = [1, 2, 3, 5, 8, 13, 21]
lens, left, k = [], N, 0
while left > 0:
    l = min(left, cyc[k % 7]); lens.append(l); left -= l; k += 1
rows = [l - 1 for l in lens if l > 1]
want = dict(islands_last=len(rows), size_1=sum(r == 1 for r in rows), size_2_10=sum(2 <= r <= 10 for r in rows),
            size_11_100=sum(11 <= r <= 100 for r in rows), size_gt100=sum(r > 100 for r in rows), largest=max(rows))
bad = 0
for cfg in ("1_orb", "2_orb", "3_orb", "4_orb", "2_metis"):
    d = json.load(open("%s/cl_%s.json" % (T, cfg))); isl = d["islands"]
    got = {k: int(isl[k]) for k in want}
    ok = got == want and isl["on_last"] and d["contacts"] == sum(rows) and d["status_last"] == "converged"
    np = int(cfg[0])
    if cfg in ("2_orb", "4_orb"): ok = ok and isl["spanning_ranks"] > 0
    steps = list(csv.DictReader(open("%s/cl_%s.csv" % (T, cfg))))
    errs = [float(s["error"]) for s in steps]
    ok = ok and len(steps) == 3 and max(errs) <= 1e-4
    print(("ok" if ok else "FAIL") + ": clusters %s: islands %s (want %s), spanning %d, %d contacts, errors per step %s, saved %.2f"
          % (cfg, got, want, isl["spanning_ranks"], d["contacts"], ["%.1e" % e for e in errs], isl["saved_fraction"]))
    bad |= not ok
sys.exit(1 if bad else 0)
PY

# The gas with -cd_islands on, the same islands on 1 and 2 ranks, every step at the tolerance;
# auto on the gas (plain: no solve needs 20 sweeps) and on the clusters (islands).
for np in 1 2; do
  mpiexec -n $np --oversubscribe "$SIM" -cd_scene gas -cd_n 3000 -cd_steps 20 -cd_islands on -cd_csv "$T/gas$np.csv" -cd_summary "$T/gas$np.json" -cd_quiet > "$T/gas.log" 2>&1 \
    || { echo "FAIL: gas on $np ranks"; tail -5 "$T/gas.log"; fail=1; }
done
"$SIM" -cd_scene gas -cd_n 3000 -cd_steps 20 -cd_islands off -cd_summary "$T/gasoff.json" -cd_csv "$T/gasoff.csv" -cd_quiet > /dev/null 2>&1 || { echo "FAIL: gas islands off"; fail=1; }
"$SIM" -cd_scene gas -cd_n 3000 -cd_steps 20 -cd_islands auto -cd_summary "$T/gasauto.json" -cd_csv "$T/gasauto.csv" -cd_quiet > /dev/null 2>&1 || { echo "FAIL: gas islands auto"; fail=1; }
"$SIM" -cd_scene clusters -cd_n $N -cd_steps 3 -cd_islands auto -cd_summary "$T/clauto.json" -cd_csv "$T/clauto.csv" -cd_quiet > /dev/null 2>&1 || { echo "FAIL: clusters islands auto"; fail=1; }
/usr/bin/python3 - "$T" <<'PY' || fail=1
import csv, json, sys
T = sys.argv[1]
bad = 0
g = {np: json.load(open("%s/gas%d.json" % (T, np))) for np in (1, 2)}
off = json.load(open("%s/gasoff.json" % T))
for np in (1, 2):
    d = g[np]; isl = d["islands"]
    errs = [float(s["error"]) for s in csv.DictReader(open("%s/gas%d.csv" % (T, np)))]
    ok = (isl["mode"] == "on" and isl["solves_on"] == d["steps"] and d["not_converged_steps"] == 0 and len(errs) == 20
          and max(errs) <= 1e-4 and isl["saved_fraction"] > 0.3)
    print(("ok" if ok else "FAIL") + ": gas on %d rank(s): islands %d (largest %d, spanning %d), max error per step %.2e, %d of %d row updates (saved %.2f)"
          % (np, isl["islands_last"], isl["largest"], isl["spanning_ranks"], max(errs), isl["row_updates"], isl["row_updates_full"], isl["saved_fraction"]))
    bad |= not ok
ok = g[1]["islands"]["islands_last"] == g[2]["islands"]["islands_last"] and g[1]["islands"]["largest"] == g[2]["islands"]["largest"]
print(("ok" if ok else "FAIL") + ": gas: the same islands on 1 and 2 ranks (%d, %d)" % (g[1]["islands"]["islands_last"], g[2]["islands"]["islands_last"]))
bad |= not ok
ok = off["islands"]["mode"] == "off" and off["islands"]["solves_on"] == 0 and off["islands"]["saved_fraction"] == 0 and off["not_converged_steps"] == 0
print(("ok" if ok else "FAIL") + ": gas with -cd_islands off: no island skipped, %d row updates (on: %d)" % (off["contact_updates"], g[1]["contact_updates"]))
bad |= not ok
au = json.load(open("%s/gasauto.json" % T))
def physics(path):  # the CSV without its wall-clock columns (t_detect, ...)
    rows = list(csv.reader(open(path)))
    keep = [k for k, c in enumerate(rows[0]) if c not in ("t_detect", "t_assemble", "t_solve", "t_integrate", "t_output", "time_imbalance")]
    return [[r[k] for k in keep] for r in rows]
same = physics("%s/gasauto.csv" % T) == physics("%s/gasoff.csv" % T)
ok = (au["islands"]["mode"] == "auto" and au["islands"]["solves_on"] == 0 and au["contact_updates"] == off["contact_updates"]
      and au["sweeps_total"] == off["sweeps_total"] and au["sweeps_total"] < 20 * au["steps"] and same)
print(("ok" if ok else "FAIL") + ": gas with -cd_islands auto: islands not built (solves of %.1f sweeps < 20), the run bitwise that of off (%s)"
      % (au["sweeps_total"] / max(1, au["steps"]), "same CSV" if same else "CSV differs"))
bad |= not ok
ca = json.load(open("%s/clauto.json" % T))
errs = [float(s["error"]) for s in csv.DictReader(open("%s/clauto.csv" % T))]
ok = (ca["islands"]["solves_on"] == ca["steps"] and ca["not_converged_steps"] == 0 and max(errs) <= 1e-4
      and ca["islands"]["saved_fraction"] > 0.1)
print(("ok" if ok else "FAIL") + ": clusters with -cd_islands auto: islands in %d of %d solves (%.1f sweeps per solve), saved %.2f of the updates, max error %.2e"
      % (ca["islands"]["solves_on"], ca["steps"], ca["sweeps_total"] / max(1, ca["steps"]), ca["islands"]["saved_fraction"], max(errs)))
bad |= not ok
sys.exit(1 if bad else 0)
PY

# The same converged impulses with and without islands (each scene is one island; on
# forced): both answers at the tolerance tol (1e-8; the 400-disk packing stalls near 6e-6
# in 2e5 sweeps, so 1e-5 there), the impulses within 100 tol of each other.
for cfg in "chain|1e-8|-cd_scene chain -cd_n 64 -cd_steps 3" "lattice|1e-8|-cd_scene lattice -cd_n 400 -cd_steps 3" "packing|1e-5|-cd_scene packing -cd_n 400 -cd_steps 3"; do
  name=${cfg%%|*}; rest=${cfg#*|}; tol=${rest%%|*}; args=${rest#*|}
  for mode in on off; do
    "$SIM" $args -cd_tol $tol -cd_max_sweeps 200000 -cd_islands $mode -cd_output "$T/${name}_$mode" -cd_summary "$T/${name}_$mode.json" -cd_quiet > /dev/null 2>&1 \
      || { echo "FAIL: $name islands $mode"; fail=1; }
  done
  /usr/bin/python3 - "$T/${name}_on" "$T/${name}_off" $name $tol <<'PY' || fail=1
import h5py, json, sys
import numpy as np
def last(path):
    f = h5py.File(path + ".h5", "r"); g = f["snapshots"][sorted(f["snapshots"].keys())[-1]]["contacts"]
    return {int(k): (a, b) for k, a, b in zip(g["key"][()], g["rn"][()], g["rt"][()])}, json.load(open(path + ".json"))
a, ja = last(sys.argv[1]); b, jb = last(sys.argv[2])
keys = sorted(set(a) | set(b))
ra = np.array([a.get(k, (0, 0)) for k in keys]); rb = np.array([b.get(k, (0, 0)) for k in keys])
rel = np.linalg.norm(ra - rb) / max(np.linalg.norm(rb), 1e-300)
tol = float(sys.argv[4])
ok = (ja["islands"]["on_last"] and not jb["islands"]["on_last"] and ja["error_last"] <= tol and jb["error_last"] <= tol
      and ja["status_last"] == "converged" and jb["status_last"] == "converged" and set(a) == set(b) and rel < 100 * tol)
print(("ok" if ok else "FAIL") + ": %s: impulses with and without islands, |R_on - R_off| / |R_off| = %.2e (%d contacts, errors %.1e / %.1e, sweeps %d / %d)"
      % (sys.argv[3], rel, len(keys), ja["error_last"], jb["error_last"], ja["sweeps_total"], jb["sweeps_total"]))
sys.exit(0 if ok else 1)
PY
done
rm -rf "$T"
exit $fail
