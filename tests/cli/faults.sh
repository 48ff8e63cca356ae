#!/usr/bin/env bash
# Reliability of the apps' output and restart (issue 10): a full disk, unwritable or odd
# output paths and damaged snapshots end with one line "<app>: error: ..." and exit 1 (on
# every rank together, no HDF5 error stack, no crash, what was written before stays
# readable); a restart from any snapshot continues bit for bit.
set -u
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
B=${1:?build dir}
SIM="$B/nscd-sim"
SOLVE="$B/nscd-solve"
PY=/usr/bin/python3
MPI="mpiexec -n 2 --oversubscribe"
FCLIB="$(dirname "$0")/../data/fclib/fc2d-siconos-problem00071.hdf5"
T=$(mktemp -d)
MNT=""
cleanup() {
  [ -n "$MNT" ] && umount "$MNT" 2>/dev/null
  rm -rf "$T"
}
trap cleanup EXIT
fail=0
# check_fail "what" "message regex" command...: exit 1, the message, one error line, no
# HDF5-DIAG, no PETSc trace, within 120 s (a rank left waiting would hang).
check_fail() {
  local what=$1 re=$2; shift 2
  out=$(timeout 120 "$@" 2>&1); rc=$?
  if [ $rc -ne 1 ]; then echo "FAIL: $what: exit code $rc (want 1)"; echo "$out" | tail -3; fail=1; return 1; fi
  if ! echo "$out" | grep -Eq "$re"; then echo "FAIL: $what did not say /$re/:"; echo "$out" | tail -3; fail=1; return 1; fi
  local n; n=$(echo "$out" | grep -c ": error: ")
  if [ "$n" != 1 ]; then echo "FAIL: $what printed $n error lines"; echo "$out" | grep ": error: "; fail=1; return 1; fi
  if echo "$out" | grep -q "HDF5-DIAG"; then echo "FAIL: $what printed the HDF5 error stack ($(echo "$out" | grep -c HDF5-DIAG) HDF5-DIAG lines)"; fail=1; return 1; fi
  if echo "$out" | grep -q "Configure options"; then echo "FAIL: $what printed a PETSc trace"; fail=1; return 1; fi
  echo "ok: $what: $(echo "$out" | grep ": error: " | cut -c1-160)"
  return 0
}

# --- 11. Output paths are checked at start-up, before the scene is built, on all ranks.
for opt in -cd_summary -cd_csv -cd_output -cd_export; do
  for run in "" "$MPI"; do
    check_fail "$run nscd-sim $opt into a missing folder" "cannot write output: $opt $T/nosuch/" \
      $run "$SIM" -cd_scene chain -cd_n 8 -cd_steps 1 $opt "$T/nosuch/out" || continue
    echo "$out" | grep -q "^scene chain" && { echo "FAIL: $opt into a missing folder: the scene was built first"; fail=1; }
  done
done
check_fail "nscd-solve -cd_json into a missing folder" "cannot write output: -cd_json $T/nosuch/s.json: folder" \
  "$SOLVE" "$FCLIB" -cd_json "$T/nosuch/s.json"
check_fail "nscd-solve -cd_save into a missing folder" "cannot write output: -cd_save" "$SOLVE" "$FCLIB" -cd_save "$T/nosuch/s.hdf5"
check_fail "nscd-sim -cd_summary onto a folder" "is a directory" "$SIM" -cd_scene chain -cd_n 8 -cd_steps 1 -cd_summary "$T"
# A read-only folder: root may write anywhere except on a read-only file system.
if [ "$(id -u)" = 0 ]; then
  mkdir -p "$T/ro" && if mount -t tmpfs -o size=64k,ro tmpfs "$T/ro" 2>/dev/null; then
    MNT="$T/ro"
    check_fail "nscd-sim -cd_summary into a read-only folder" "folder $T/ro of .* is not writable" \
      $MPI "$SIM" -cd_scene chain -cd_n 8 -cd_steps 1 -cd_summary "$T/ro/s.json"
    umount "$T/ro"; MNT=""
  else echo "SKIP: read-only folder (mount -t tmpfs -o ro failed)"; fi
else
  mkdir -p "$T/ro" && chmod 555 "$T/ro"
  check_fail "nscd-sim -cd_summary into a read-only folder" "is not writable" "$SIM" -cd_scene chain -cd_n 8 -cd_steps 1 -cd_summary "$T/ro/s.json"
fi
# HDF5 errors are one line (with HDF5's own reason), not its error stack.
echo "not an HDF5 file" > "$T/junk.h5"
check_fail "nscd-sim -cd_load of a file that is not HDF5" "cannot open HDF5 file $T/junk.h5 \(.+\)" "$SIM" -cd_scene chain -cd_n 8 -cd_steps 1 -cd_load "$T/junk.h5"

# --- 7, 8. Every write is checked; the summary writer keeps what it writes to.
# As root, private device nodes: a writer that renames over its target (the defect) must
# not replace the system's /dev/full and /dev/null.
FULL=/dev/full NULLDEV=/dev/null
if [ "$(id -u)" = 0 ] && mknod -m 666 "$T/full" c 1 7 2>/dev/null && mknod -m 666 "$T/null" c 1 3 2>/dev/null \
   && ! echo x 2>/dev/null > "$T/full"; then
  FULL="$T/full" NULLDEV="$T/null"
fi
check_fail "nscd-solve -cd_json $FULL" "cannot write $FULL: No space left on device" "$SOLVE" "$FCLIB" -cd_json $FULL
check_fail "nscd-sim -cd_summary $FULL" "cannot write $FULL: No space left on device" "$SIM" -cd_scene chain -cd_n 8 -cd_steps 2 -cd_summary $FULL
check_fail "nscd-sim -cd_summary $FULL on 2 ranks" "cannot write $FULL" $MPI "$SIM" -cd_scene chain -cd_n 8 -cd_steps 2 -cd_summary $FULL
check_fail "nscd-sim -cd_csv $FULL on 2 ranks" "cannot write CSV file $FULL" $MPI "$SIM" -cd_scene chain -cd_n 8 -cd_steps 2 -cd_csv $FULL
[ -c $FULL ] && echo "ok: $FULL is still a character device" || { echo "FAIL: $FULL was replaced"; fail=1; }
"$SIM" -cd_scene chain -cd_n 8 -cd_steps 1 -cd_summary "$NULLDEV" > /dev/null 2>&1 && [ -c $NULLDEV ] \
  && echo "ok: -cd_summary $NULLDEV writes the device in place" || { echo "FAIL: -cd_summary $NULLDEV"; fail=1; }
mkdir -p "$T/real" && ln -s real/target.json "$T/link.json"
"$SIM" -cd_scene chain -cd_n 8 -cd_steps 1 -cd_summary "$T/link.json" > /dev/null 2>&1 || { echo "FAIL: -cd_summary onto a symlink"; fail=1; }
if [ -L "$T/link.json" ] && $PY -c "import json,sys; d=json.load(open(sys.argv[1])); sys.exit(0 if d['particles']==8 else 1)" "$T/real/target.json"; then
  echo "ok: -cd_summary onto a symlink keeps the link, its target has the summary"
else echo "FAIL: -cd_summary onto a symlink: link $(stat -c %F "$T/link.json"), target $(ls "$T/real")"; fail=1; fi
"$SOLVE" "$FCLIB" -cd_json "$T/link.json" > /dev/null 2>&1 && [ -L "$T/link.json" ] \
  && $PY -c "import json,sys; sys.exit(0 if json.load(open(sys.argv[1]))['contacts'] == 89 else 1)" "$T/real/target.json" \
  && echo "ok: nscd-solve -cd_json onto the symlink writes its target" || { echo "FAIL: nscd-solve -cd_json onto a symlink"; fail=1; }

# --- 2. Snapshots onto a full disk: one error line, exit 1, the snapshots before it readable.
if [ "$(id -u)" = 0 ] && mkdir -p "$T/small" && mount -t tmpfs -o size=256k tmpfs "$T/small" 2>/dev/null; then
  MNT="$T/small"
  if check_fail "snapshots onto a full 256k tmpfs" "snapshot 1 \(step 2\) was not written, the file keeps the 1 before it" \
       "$SIM" -cd_scene chain -cd_n 511 -cd_steps 20 -cd_output_every 1 -cd_output "$T/small/out"; then
    h5dump "$T/small/out.h5" > /dev/null 2>&1 && echo "ok: h5dump reads the snapshot file" || { echo "FAIL: h5dump cannot read the file"; fail=1; }
    $PY - "$T/small/out.h5" <<'PY' || fail=1
import h5py, sys
f = h5py.File(sys.argv[1], "r")
names = sorted(f["snapshots"])
x = f["snapshots"][names[0]]["particles"]["x"][()]
ok = names == ["000000"] and x.shape == (511, 3)
print(("ok" if ok else "FAIL") + ": h5py reads the snapshots written before the disk filled: %s" % names)
sys.exit(0 if ok else 1)
PY
  fi
  umount "$T/small"; MNT=""
else
  echo "SKIP: full-disk test (needs root and mount -t tmpfs)"
fi

# --- 10. A restart continues bit for bit from any snapshot (here step 13, not a multiple
# of -cd_sort_interval 20), on 1 and on 2 ranks (load balancing by time off: not
# deterministic).
cat > "$T/same.py" <<'PY'
import h5py, sys, numpy as np
def last(p):
    f = h5py.File(p, "r"); return f["snapshots"][sorted(f["snapshots"])[-1]]
a, b = last(sys.argv[1]), last(sys.argv[2])
bad = []
def walk(x, y, path):
    for k in x:
        if isinstance(x[k], h5py.Group): walk(x[k], y[k], path + "/" + k)
        elif k not in y or x[k].shape != y[k].shape or not np.array_equal(x[k][()], y[k][()]): bad.append(path + "/" + k)
walk(a, b, "")
for k in ("step", "time"):
    if a.attrs[k] != b.attrs[k]: bad.append("@" + k)
print(("ok" if not bad else "FAIL") + ": %s: restart from step 13 %s" % (sys.argv[3], "bitwise identical to the uninterrupted run" if not bad else "differs in " + ", ".join(bad)))
sys.exit(1 if bad else 0)
PY
R="-cd_scene shear -cd_n 60 -cd_quiet -cd_lb_threshold -1"
for run in "" "$MPI"; do
  tag=${run:+2 ranks}; tag=${tag:-1 rank}
  $run "$SIM" $R -cd_steps 40 -cd_output "$T/full" > /dev/null 2>&1 \
    && $run "$SIM" $R -cd_steps 13 -cd_output "$T/part" > /dev/null 2>&1 \
    && $run "$SIM" $R -cd_steps 27 -cd_load "$T/part.h5" -cd_output "$T/rest" > "$T/rest.log" 2>&1 \
    || { echo "FAIL: restart runs ($tag)"; tail -3 "$T/rest.log"; fail=1; continue; }
  $PY "$T/same.py" "$T/full.h5" "$T/rest.h5" "$tag" || fail=1
done

# --- 9. Damaged snapshots are refused with the reason, on every rank together.
"$SIM" -cd_scene shear -cd_n 60 -cd_steps 2 -cd_output "$T/good" > /dev/null 2>&1 || { echo "FAIL: the good snapshot"; fail=1; }
$PY - "$T/good.h5" "$T" <<'PY' || fail=1
import h5py, shutil, sys
src, d = sys.argv[1], sys.argv[2]
def damaged(name, fn):
    p = "%s/%s.h5" % (d, name)
    shutil.copy(src, p)
    with h5py.File(p, "r+") as f:
        for k in f["snapshots"]: fn(f["snapshots"][k])
def ids(value):
    def fn(g):
        pg = g["particles"]; n = pg["id"].shape[0]
        del pg["id"]; pg["id"] = value(n)
    return fn
import numpy as np
damaged("dup", ids(lambda n: np.zeros(n, dtype=np.int64)))
damaged("big", ids(lambda n: np.arange(n, dtype=np.int64) + 2**31 + 5))
def nowalls(g): del g["walls"]
damaged("nowalls", nowalls)
def empty(g):
    pg = g["particles"]
    for k in list(pg):
        shape = (0,) + pg[k].shape[1:]; dt = pg[k].dtype
        del pg[k]; pg.create_dataset(k, shape=shape, dtype=dt)
damaged("empty", empty)
print("ok: damaged copies of a good snapshot written")
PY
L="-cd_scene shear -cd_n 60 -cd_steps 1"
for run in "" "$MPI"; do
  check_fail "${run:+2 ranks: }restart from a snapshot whose ids are all 0" "particle id 0 appears more than once" $run "$SIM" $L -cd_load "$T/dup.h5"
  check_fail "${run:+2 ranks: }restart from a snapshot with ids above 2^31" "particle id 2147483653 outside \[0, 2\^31 - 1\]" $run "$SIM" $L -cd_load "$T/big.h5"
  check_fail "${run:+2 ranks: }restart of the shear scene from a snapshot without walls" "has no walls, but scene shear has 2" $run "$SIM" $L -cd_load "$T/nowalls.h5"
  check_fail "${run:+2 ranks: }restart from a snapshot with no particles" "has no particles" $run "$SIM" $L -cd_load "$T/empty.h5"
done
exit $fail
