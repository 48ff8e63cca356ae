#!/usr/bin/env bash
# nscd-solve on the shared FCLIB files: JSON with the required fields, solutions that
# meet the tolerance on 1 and 3 ranks, the saved solution read back as a warm start,
# and bad input rejected with one clear line and a non-zero exit.
set -u
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
B=${1:?build dir}
S="$B/nscd-solve"
D="$(dirname "$0")/../data/fclib"
T=$(mktemp -d)
fail=0
check() {  # check np file "solver [options]" tol
  out=$(mpiexec -n "$1" --oversubscribe "$S" "$D/$2" -cd_solver_type $3 -cd_tol "$4" -cd_max_sweeps 20000 -cd_options_strict 2>&1) || { echo "FAIL: $*: exit $?"; echo "$out" | tail -3; fail=1; return; }
  echo "$out" | tail -1 | /usr/bin/python3 -c '
import json, sys
d = json.loads(sys.stdin.read())
need = ["contacts", "dim", "solver", "ranks", "sweeps", "error", "error_siconos", "time", "status", "reason"]
miss = [k for k in need if k not in d]
assert not miss, miss
if d["solver"] == "anderson":
    assert all(k in d for k in ("npc_solver", "omega", "anderson", "anderson_restarts", "anderson_races", "anderson_off_sweep")), d
if d["solver"] in ("nlgs", "jacobi"):
    assert "omega" in d and "anderson" not in d, d
if d["solver"] == "newton":
    assert all(k in d for k in ("newton_its", "ksp_its", "ls_backtracks", "fallbacks", "fallback_sweeps", "ksp_failures", "lu")), d
assert d["reason"] == "converged_tol", d["reason"]
assert d["status"] == "converged" and d["error"] <= float(sys.argv[1]), (d["status"], d["error"])
assert d["ranks"] == int(sys.argv[2])
print("ok: %s %s np=%d sweeps=%d error=%.2e" % (sys.argv[3], d["solver"], d["ranks"], d["sweeps"], d["error"]))
' "$4" "$1" "$2" || { echo "FAIL: $*"; fail=1; }
}
for np in 1 3; do
  check $np fc2d-siconos-problem00031.hdf5 anderson 1e-8
  check $np fc2d-siconos-problem00071.hdf5 nlgs 1e-8
  check $np fc2d-siconos-problem00071.hdf5 apgd 1e-8
  check $np fc3d-lmgc90-periobox-60.hdf5 anderson 1e-6
  check $np fc3d-fclib-boxes-stack-48.hdf5 apgd 1e-6
  check $np fc3d-fclib-boxes-stack-48.hdf5 anderson 1e-6
  check $np fc3d-fclib-boxes-stack-48.hdf5 "anderson -cd_npc_solver_type jacobi -cd_anderson_m 20" 1e-6
done
# The race's window is an option: on the boxes stack (1 rank) the default window (500
# sweeps) starts no race, a window of 50 starts at least one, and both converge.
races() { "$S" "$D/fc3d-fclib-boxes-stack-48.hdf5" -cd_solver_type anderson -cd_tol 1e-6 -cd_max_sweeps 20000 "$@" 2>&1 | tail -1 |
  /usr/bin/python3 -c 'import json, sys; d = json.loads(sys.stdin.read()); assert d["status"] == "converged", d; print(d["anderson_races"])'; }
r0=$(races) && r1=$(races -cd_anderson_window 50) && [ "$r0" = 0 ] && [ "$r1" -ge 1 ] \
  && echo "ok: anderson races on the boxes stack: $r0 (default window), $r1 (window 50)" \
  || { echo "FAIL: -cd_anderson_window: races $r0 / $r1"; fail=1; }
if out=$("$S" "$D/fc2d-siconos-problem00071.hdf5" -cd_anderson_window -3 2>&1); then echo "FAIL: -cd_anderson_window -3 accepted"; fail=1
else echo "$out" | grep -q -- "-cd_anderson_window must be >= 0" && echo "ok: -cd_anderson_window -3 rejected" || { echo "FAIL: message: $out"; fail=1; }; fi
# -cd_anderson_plain_start: a solve the plain sweeps finish within it is exactly plain nlgs
# (00071: the same sweeps and the same error to the last digit, where anderson alone takes 18),
# and past it the acceleration still starts (the boxes stack converges, which plain sweeps
# do not in 20 000); a negative value is rejected.
sw() { "$S" "$D/$1" -cd_tol "$2" -cd_max_sweeps 20000 "${@:3}" 2>&1 | tail -1 |
  /usr/bin/python3 -c 'import json, sys; d = json.loads(sys.stdin.read()); print(d["status"], d["sweeps"], repr(d["error"]))'; }
p_nlgs=$(sw fc2d-siconos-problem00071.hdf5 1e-8 -cd_solver_type nlgs)
p_ps=$(sw fc2d-siconos-problem00071.hdf5 1e-8 -cd_solver_type anderson -cd_anderson_plain_start 500)
p_aa=$(sw fc2d-siconos-problem00071.hdf5 1e-8 -cd_solver_type anderson)
b_ps=$(sw fc3d-fclib-boxes-stack-48.hdf5 1e-6 -cd_solver_type anderson -cd_anderson_plain_start 500)
b_nlgs=$(sw fc3d-fclib-boxes-stack-48.hdf5 1e-6 -cd_solver_type nlgs)
if [ "$p_ps" = "$p_nlgs" ] && [ "$p_aa" != "$p_nlgs" ] && [ "${b_ps%% *}" = converged ] && [ "${b_nlgs%% *}" != converged ]; then
  echo "ok: -cd_anderson_plain_start 500: 00071 $p_ps (= nlgs; anderson $p_aa), boxes stack $b_ps (nlgs $b_nlgs)"
else echo "FAIL: -cd_anderson_plain_start: 00071 $p_ps / nlgs $p_nlgs / anderson $p_aa; boxes stack $b_ps / nlgs $b_nlgs"; fail=1; fi
if out=$("$S" "$D/fc2d-siconos-problem00071.hdf5" -cd_anderson_plain_start -1 2>&1); then echo "FAIL: -cd_anderson_plain_start -1 accepted"; fail=1
else echo "$out" | grep -q -- "-cd_anderson_plain_start must be >= 0" && echo "ok: -cd_anderson_plain_start -1 rejected" || { echo "FAIL: message: $out"; fail=1; }; fi
# newton to 1e-10 on every file (1 and 3 ranks), its KSP options accepted under -cd_options_strict.
for np in 1 3; do
  for f in fc2d-siconos-problem00031.hdf5 fc2d-siconos-problem00071.hdf5 fc3d-fclib-boxes-stack-48.hdf5 fc3d-lmgc90-periobox-60.hdf5; do
    check $np $f newton 1e-10
  done
  check $np fc2d-siconos-problem00071.hdf5 "newton -cd_newton_ksp_type preonly -cd_newton_pc_type lu -cd_newton_pc_factor_mat_solver_type mumps" 1e-10
done
# newton stopped by its cap says so: status max_sweeps, reason diverged_max_sweeps, error above tol.
out=$("$S" "$D/fc3d-fclib-boxes-stack-48.hdf5" -cd_solver_type newton -cd_tol 1e-10 -cd_max_sweeps 2 2>&1 | tail -1)
echo "$out" | /usr/bin/python3 -c '
import json, sys
d = json.loads(sys.stdin.read())
assert d["status"] == "max_sweeps" and d["reason"] == "diverged_max_sweeps" and d["sweeps"] == 2 and d["error"] > 1e-10, d
print("ok: newton capped at 2 iterations reports max_sweeps, error %.2e" % d["error"])' || { echo "FAIL: newton max_sweeps: $out"; fail=1; }
h=$("$S" -help -cd_solver_type newton 2>&1)
echo "$h" | grep -q -- "-cd_newton_ls_max" && echo "$h" | grep -q -- "-cd_newton_fallback_sweeps" && ! echo "$h" | grep -q -- "-cd_anderson_m" \
  || { echo "FAIL: -help of newton"; fail=1; }
# Save, then restart from the saved solution: converged at once.
"$S" "$D/fc2d-siconos-problem00071.hdf5" -cd_tol 1e-10 -cd_save "$T/sol.hdf5" > /dev/null || { echo "FAIL: save"; fail=1; }
h5dump -d /solution/r "$T/sol.hdf5" > /dev/null || { echo "FAIL: /solution/r missing"; fail=1; }
out=$("$S" "$T/sol.hdf5" -cd_guess -cd_tol 1e-9 2>&1 | tail -1)
echo "$out" | grep -q '"sweeps": 0' || { echo "FAIL: restart from the saved solution: $out"; fail=1; }
# The solver object's options: the common ones always, a type's own only for that type,
# the inner solver's under -cd_npc_; View prints the inner solver.
h=$("$S" -help 2>&1)
echo "$h" | grep -q -- "-cd_tol" && echo "$h" | grep -q -- "-cd_anderson_m" && echo "$h" | grep -q -- "-cd_npc_solver_type" \
  && ! echo "$h" | grep -q -- "-cd_apgd_power_its" || { echo "FAIL: -help of the default anderson solver"; fail=1; }
h=$("$S" -help -cd_solver_type apgd 2>&1)
echo "$h" | grep -q -- "-cd_apgd_power_its" && ! echo "$h" | grep -q -- "-cd_anderson_m" || { echo "FAIL: -help of apgd"; fail=1; }
v=$("$S" "$D/fc2d-siconos-problem00071.hdf5" -cd_solver_view -cd_npc_solver_type jacobi -cd_npc_omega 0.7 2>&1)
echo "$v" | grep -q "solver anderson" && echo "$v" | grep -q "solver jacobi" && echo "$v" | grep -q "omega 0.7" \
  || { echo "FAIL: -cd_solver_view: $v" | head -5; fail=1; }
# Bad input.
for args in "/nonexistent.hdf5" "$D/README.md" "$D/fc2d-siconos-problem00031.hdf5 -cd_solver_type nosuch" "$D/fc2d-siconos-problem00031.hdf5 -cd_tol -1" \
    "$D/fc2d-siconos-problem00031.hdf5 -cd_npc_solver_type anderson" "$D/fc2d-siconos-problem00031.hdf5 -cd_npc_solver_type apgd" \
    "$D/fc2d-siconos-problem00031.hdf5 -cd_anderson_m 0" "$D/fc2d-siconos-problem00031.hdf5 -cd_solver_type mixed" \
    "$D/fc2d-siconos-problem00031.hdf5 -cd_solver_type newton -cd_newton_forcing 2" \
    "$D/fc2d-siconos-problem00031.hdf5 -cd_solver_type newton -cd_newton_ksp_type nosuch"; do
  out=$($S $args 2>&1); rc=$?
  if [ $rc -eq 0 ] || ! echo "$out" | grep -q "nscd-solve: error:"; then echo "FAIL: nscd-solve $args: rc=$rc $out" | head -3; fail=1; else echo "ok: rejected $args"; fi
done
rm -rf "$T"
exit $fail
