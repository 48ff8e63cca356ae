# Sourced by tests/cli/*.sh that drive nscd-sim: the MPI-as-root environment, $SIM, a temp
# dir $T, the failure flag $fail, and expect_fail (a bad command line must end with a
# message matching the regex, a non-zero exit and no PETSc trace).
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
B=${1:?build dir}
SIM="$B/nscd-sim"
T=$(mktemp -d)
fail=0
expect_fail() {  # expect_fail "message regex" args...
  local re=$1; shift
  out=$("$SIM" "$@" 2>&1); rc=$?
  if [ $rc -eq 0 ]; then echo "FAIL: nscd-sim $* exited 0"; fail=1; return; fi
  if ! echo "$out" | grep -Eq "$re"; then echo "FAIL: nscd-sim $* did not say /$re/:"; echo "$out" | tail -5; fail=1; return; fi
  if echo "$out" | grep -q "Configure options"; then echo "FAIL: nscd-sim $* printed a PETSc trace"; fail=1; fi
  echo "ok: rejected $* ($(echo "$out" | grep -E "$re" | head -1))"
}
