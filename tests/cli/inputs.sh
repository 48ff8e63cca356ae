#!/usr/bin/env bash
# Hostile input (issue 10): each case ends with one clear line and exit 1 on every rank,
# within seconds; never a hang, a wrapped integer, a backtrace or a false "converged".
set -u
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
B=${1:?build dir}
SIM="$B/nscd-sim"; SOLVE="$B/nscd-solve"; BENCH="$B/nscd-bench"
D="${NSCD_SOURCE_DIR:-$(dirname "$0")/../..}/tests/data/fclib"
PY=/usr/bin/python3
T=$(mktemp -d)
fail=0
# expect_fail SECONDS "message regex" command...: exit non-zero, the message, no trace.
expect_fail() {
  local secs=$1 re=$2; shift 2
  local t0=$SECONDS
  out=$(timeout $((secs + 30)) "$@" 2>&1); rc=$?
  local dt=$((SECONDS - t0))
  if [ $rc -eq 0 ]; then echo "FAIL: $* exited 0"; fail=1; return; fi
  if [ $rc -eq 124 ]; then echo "FAIL: $* hung (killed after $((secs + 30)) s)"; fail=1; return; fi
  if [ $dt -gt "$secs" ]; then echo "FAIL: $* took $dt s (> $secs s)"; fail=1; fi
  if ! echo "$out" | grep -Eq "$re"; then echo "FAIL: $* did not say /$re/:"; echo "$out" | tail -5; fail=1; return; fi
  if echo "$out" | grep -Eq "Configure options|terminate called|Backtrace|Segmentation|HDF5-DIAG"; then
    echo "FAIL: $* printed a trace:"; echo "$out" | grep -E "Configure options|terminate called|Backtrace|Segmentation|HDF5-DIAG" | head -3; fail=1; fi
  echo "ok ($dt s): $* -> $(echo "$out" | grep -E "$re" | head -1 | cut -c1-160)"
}

# 1. A check that fails on one rank's data stops every rank (this hung in MPI_Alltoall).
expect_fail 20 "Periodic box length .* shorter than two interaction ranges" \
  mpiexec -n 2 --oversubscribe "$SIM" -cd_scene gas -cd_n 2 -cd_steps 3
expect_fail 20 "Periodic box length .* shorter than two interaction ranges" \
  mpiexec -n 3 --oversubscribe "$SIM" -cd_scene gas -cd_n 2 -cd_steps 3

# ... and a fault on one rank alone (injected: NSCD_FAULT_RANK) ends the job after the
#     wait (NSCD_ERROR_WAIT s) instead of leaving the other rank in its collective.
expect_fail 25 "error on rank 1: injected fault" env NSCD_FAULT_RANK=1 NSCD_ERROR_WAIT=3 \
  mpiexec -n 2 --oversubscribe "$SIM" -cd_scene packing -cd_n 400 -cd_steps 50

# 3. Out of memory: refused before the build from the estimate, or a clean message when an
#    allocation fails later (this ended in std::bad_alloc's backtrace).
if [ -n "${NSCD_SANITIZE:-}" ]; then
  # AddressSanitizer maps terabytes of shadow memory at start: it cannot run under ulimit -v.
  echo "SKIP: the ulimit -v cases under the sanitizer (AddressSanitizer needs its shadow memory)"
else
expect_fail 20 "cannot allocate .* GiB for scene chain with 2147483647 disks" \
  bash -c "ulimit -v 3000000; exec $SIM -cd_scene chain -cd_n 2147483647"
expect_fail 60 "out of memory|cannot allocate" \
  bash -c "ulimit -v 3000000; exec $SIM -cd_scene chain -cd_n 5000000 -cd_steps 1"
fi

# 4. Integers that do not fit PetscInt (32-bit here) are refused, not wrapped (-cd_n
#    4294967312 ran 16 disks, -cd_steps 4294967298 two steps).
expect_fail 10 "cd_n 4294967312 is out of range" "$SIM" -cd_scene chain -cd_n 4294967312
expect_fail 10 "cd_steps 4294967298 is out of range" "$SIM" -cd_scene chain -cd_steps 4294967298
expect_fail 10 "cd_max_sweeps -4294967295 is out of range" "$SIM" -cd_scene chain -cd_max_sweeps -4294967295
expect_fail 10 "cd_max_sweeps 99999999999 is out of range" "$SOLVE" "$D/fc2d-siconos-problem00031.hdf5" -cd_max_sweeps 99999999999
expect_fail 10 "cd_bench_sweeps 4294967298 is out of range" "$BENCH" -cd_bench_sweeps 4294967298
expect_fail 10 "cd_bench_sizes 4294967312 is out of range" "$BENCH" -cd_bench_sizes 1000,4294967312

# 6. A tolerance that accepts anything (inf, 1e300, >= 1) or a non-finite real is refused.
expect_fail 10 "cd_tol inf is not a finite number" "$SIM" -cd_scene chain -cd_tol inf
expect_fail 10 "cd_tol .* must lie in \(0, 1\)" "$SIM" -cd_scene chain -cd_tol 1e300
expect_fail 10 "cd_tol .* must lie in \(0, 1\)" "$SOLVE" "$D/fc2d-siconos-problem00031.hdf5" -cd_tol 1e300
expect_fail 10 "cd_tol nan is not a finite number" "$SOLVE" "$D/fc2d-siconos-problem00031.hdf5" -cd_tol nan
expect_fail 10 "cd_pressure inf is not a finite number" "$SIM" -cd_scene packing -cd_pressure inf

# 12. A misspelled option is reported (a warning), an error with -cd_options_strict.
out=$("$SIM" -cd_scene chain -cd_n 4 -cd_steps 1 -cd_stpes 10 2>&1)
echo "$out" | grep -q "WARNING: option -cd_stpes 10 was given but never used" && echo "ok: -cd_stpes warned" \
  || { echo "FAIL: -cd_stpes not reported"; echo "$out" | tail -3; fail=1; }
expect_fail 10 "unused option\(s\) -cd_stpes" "$SIM" -cd_scene chain -cd_n 4 -cd_steps 1 -cd_stpes 10 -cd_options_strict
expect_fail 10 "unused option\(s\) -cd_nlgs_order" "$SOLVE" "$D/fc2d-siconos-problem00031.hdf5" -cd_nlgs_order fixed -cd_options_strict
# ... and options that are used are not reported (no false alarms on a run using many).
out=$(mpiexec -n 2 --oversubscribe "$SIM" -cd_scene shear -cd_n 100 -cd_steps 2 -cd_velocity 1 -cd_mu_wall 0.3 -cd_partition_type metis \
      -cd_lb_threshold 0.1 -cd_solver_type nlgs -cd_nlgs_order fixed -cd_tol 1e-4 -cd_measure_every 1 -cd_options_strict 2>&1) \
  && echo "ok: a run with many options has none unused" || { echo "FAIL: false unused-option report"; echo "$out" | tail -3; fail=1; }

# 5. A huge friction coefficient must not blind the error: nscd-solve on 00071 with every
#    mu = 1e8 said "converged" at error 5e-9 with u_N = -10.3 at a contact. The saved
#    solution is checked independently here (u = W r + q from the file's CSC matrix): if
#    the solver says converged, Signorini holds (no penetration, no force on an opening
#    contact) to the tolerance.
$PY - "$D/fc2d-siconos-problem00071.hdf5" "$T/mu1e8.hdf5" <<'PY' || { echo "FAIL: could not build the mu = 1e8 problem"; fail=1; }
import h5py, shutil, sys
shutil.copy(sys.argv[1], sys.argv[2])
with h5py.File(sys.argv[2], "r+") as f:
    f["fclib_local/vectors/mu"][...] = 1e8
PY
for np in 1 2; do
  for s in anderson nlgs apgd "anderson -cd_npc_solver_type jacobi"; do
    mpiexec -n $np --oversubscribe "$SOLVE" "$T/mu1e8.hdf5" -cd_solver_type $s -cd_max_sweeps 3000 -cd_save "$T/sol.hdf5" -cd_json "$T/sol.json" > "$T/log" 2>&1
    $PY - "$T/sol.hdf5" "$T/sol.json" "np $np $s" <<'PY' || fail=1
import h5py, json, sys
import numpy as np
d = json.load(open(sys.argv[2]))
with h5py.File(sys.argv[1], "r") as f:
    g = f["fclib_local"]
    n, m = int(g["W/n"][()]), int(g["W/m"][()])
    p, i, x = g["W/p"][()], g["W/i"][()], g["W/x"][()]
    q = g["vectors/q"][()]
    r = f["solution/r"][()]
u = q.copy()
for c in range(n):                      # CSC: column c
    for k in range(p[c], p[c + 1]):
        u[i[k]] += x[k] * r[c]
rn, un = r[0::2], u[0::2]
sig = np.linalg.norm(np.minimum(rn, un)) / np.linalg.norm(q)
pen = max(0.0, -un.min())
tag = sys.argv[3]
if d["status"] == "converged" and not (sig <= 1.01 * d["tol"] and abs(sig - d["error_signorini"]) <= 1e-3 * max(sig, 1e-14) + 1e-15):
    print(f"FAIL: {tag}: converged, but Signorini residual {sig:.3e} (reported {d['error_signorini']:.3e}), penetration u_n = {-pen:.3e}")
    sys.exit(1)
print(f"ok: mu = 1e8, {tag}: status {d['status']} after {d['sweeps']} sweeps, natural map {d['error']:.2e}, Signorini {sig:.2e}, min u_n {un.min():.2e}")
PY
  done
done

rm -rf "$T"
exit $fail
