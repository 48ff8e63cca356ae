#!/usr/bin/env bash
# The coarse slab correction (-cd_coarse_slab): bad values are rejected; on a tall packing
# (10 wide, ~150 high) solved from zero impulses to the natural-map tolerance, plain nlgs
# stops with the load stuck near the top wall (the slow mode of a tall column), while with
# the correction sigma_yy is the confining pressure from the bottom to the top, on 1 and 2
# ranks, and the answer meets the same tolerance.
set -u
. "$(dirname "$0")/../support/cli_common.sh"
expect_fail "coarse_slab -1.? must be >= 0" -cd_scene packing -cd_n 200 -cd_coarse_slab -1
expect_fail "coarse_interval must be >= 1" -cd_scene packing -cd_n 200 -cd_coarse_slab 2 -cd_coarse_interval 0
expect_fail "coarse_damping 1.5 must lie in" -cd_scene packing -cd_n 200 -cd_coarse_slab 2 -cd_coarse_damping 1.5
expect_fail "do not run the coarse slab correction" -cd_scene packing -cd_n 200 -cd_coarse_slab 2 -cd_virtual_ranks 2
expect_fail "not as the inner sweep of anderson" -cd_scene packing -cd_n 200 -cd_solver_type anderson -cd_npc_coarse_slab 2

"$SIM" -cd_scene packing -cd_n 2000 -cd_lx 10 -cd_packing_prep grow -cd_steps 0 -cd_packing_save "$T/p" -cd_quiet > /dev/null || { echo "FAIL: packing"; exit 1; }
common="-cd_load $T/p.h5 -cd_steps 1 -cd_from_scratch -cd_max_sweeps 100000 -cd_tol 1e-4 -cd_measure all -cd_quiet"
"$SIM" $common -cd_summary "$T/plain.json" > /dev/null || { echo "FAIL: plain run"; fail=1; }
"$SIM" $common -cd_coarse_slab 2 -cd_summary "$T/c1.json" > /dev/null || { echo "FAIL: coarse run"; fail=1; }
mpiexec -n 2 --oversubscribe "$SIM" $common -cd_coarse_slab 2 -cd_summary "$T/c2.json" > /dev/null || { echo "FAIL: coarse run on 2 ranks"; fail=1; }
/usr/bin/python3 - "$T/plain.json" "$T/c1.json" "$T/c2.json" <<'PY' || fail=1
import json, sys
P = 0.25
def profile(path):
    d = json.load(open(path)); s = d["measurements"]["sigma_yy_profile"]; n = len(s)
    lo = sum(s[: n // 5]) / (n // 5); hi = sum(s[-(n // 5):]) / (n // 5)
    return d, lo, hi
bad = 0
d, lo, hi = profile(sys.argv[1])
ok = d["status_last"] == "converged" and d["error_last"] <= 1e-4 and lo < 0.5 * P
print(("ok" if ok else "FAIL") + ": plain nlgs: %d sweeps, error %.2e, sigma_yy bottom fifth %.4f, top fifth %.4f (P %.2f): the load has not reached the bottom"
      % (d["sweeps_total"], d["error_last"], lo, hi, P))
bad |= not ok
for path, ranks in ((sys.argv[2], 1), (sys.argv[3], 2)):
    d, lo, hi = profile(path)
    ok = (d["status_last"] == "converged" and d["error_last"] <= 1e-4 and d["coarse_corrections_total"] > 0
          and abs(lo / P - 1) < 0.05 and abs(hi / P - 1) < 0.05)
    print(("ok" if ok else "FAIL") + ": coarse on %d rank(s): %d sweeps, %d corrections, error %.2e, sigma_yy bottom fifth %.4f, top fifth %.4f (P %.2f)"
          % (ranks, d["sweeps_total"], d["coarse_corrections_total"], d["error_last"], lo, hi, P))
    bad |= not ok
sys.exit(1 if bad else 0)
PY
rm -rf "$T"
exit $fail
