#!/usr/bin/env bash
# The cost of the 3D contact update on the assembled path (issue 14 part 1: the local solve
# solve_local_3d, include/nscd/ncp/local3d.hpp), binaries against each other, on the FCLIB
# files of tests/data (the 2D ones as a control: their local solve is not touched).
#   runs/local3d/run.sh NAME=BIN/nscd-solve [NAME=BIN/nscd-solve ...]
#   e.g. runs/local3d/run.sh ref=/work/ref/build/nscd-solve before=/work/before/build/nscd-solve after=build/nscd-solve
# Per file and binary, 3 interleaved repetitions on one rank:
#   fixed: plain nlgs, 3000 sweeps to a tolerance no solve reaches (-cd_tol 1e-30): the cost
#          per contact update, of the sweeps (time_sweeps / (sweeps x contacts), nscd-solve's
#          ns_per_contact_update; not in 7058a50's JSON) and of the solve (time / (sweeps x
#          contacts), with the error checks: after every sweep in 7058a50, spaced since);
#   nlgs, anderson: to -cd_tol 1e-8 (at most 10^5 sweeps): sweeps, error and time.
# Writes points.csv here and prints the medians (table.py).
set -eu
HERE=$(cd "$(dirname "$0")" && pwd); ROOT=$(cd "$HERE/../.." && pwd)
FILES="fc3d-lmgc90-periobox-60 fc3d-fclib-boxes-stack-48 fc2d-siconos-problem00071 fc2d-siconos-problem00031"
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
T=$(mktemp -d); trap 'rm -rf "$T"' EXIT
echo "file,binary,rep,case,contacts,sweeps,error,time,time_sweeps,ns_per_update,ns_per_update_solve,git" > "$HERE/points.csv"
for rep in 1 2 3; do
  for f in $FILES; do
    for case in fixed nlgs anderson; do
      for nb in "$@"; do
        name=${nb%%=*}; bin=${nb#*=}
        # builds before -cd_solver_type anderson (7058a50): nlgs with -cd_anderson m
        if "$bin" -help 2>&1 | grep -q "one of) nlgs jacobi apgd vi (assembled_solve)"; then
          plain="-cd_solver_type nlgs -cd_anderson 0"; acc="-cd_solver_type nlgs -cd_anderson 20"
        else
          plain="-cd_solver_type nlgs"; acc="-cd_solver_type anderson"
        fi
        case $case in
          fixed) args="$plain -cd_tol 1e-30 -cd_max_sweeps 3000";;
          nlgs) args="$plain -cd_tol 1e-8 -cd_max_sweeps 100000";;
          anderson) args="$acc -cd_tol 1e-8 -cd_max_sweeps 100000";;
        esac
        "$bin" -cd_file "$ROOT/tests/data/fclib/$f.hdf5" $args > "$T/log" 2>&1 || { echo "failed: $name $f $case"; continue; }
        /usr/bin/python3 - "$T/log" "$f,$name,$rep,$case" "$bin" >> "$HERE/points.csv" <<'PY'
import json, subprocess, sys
t = open(sys.argv[1]).read()
d = json.loads(t[t.index("{"):t.rindex("}") + 1])
print("%s,%d,%d,%.6g,%.6g,%.6g,%.1f,%.1f,%s" % (sys.argv[2], d["contacts"], d["sweeps"], d["error"], d["time"],
      d.get("time_sweeps", float("nan")), d.get("ns_per_contact_update", float("nan")),
      1e9 * d["time"] / (d["sweeps"] * d["contacts"]), d.get("git_rev", "")))
PY
      done
    done
  done
done
/usr/bin/python3 "$HERE/table.py" "$HERE/points.csv" | tee "$HERE/table.md"
