#!/usr/bin/env bash
# The part dependency graph (docs/architecture.md) is acyclic and every header lives in a
# part folder: scripts/check_deps.py on the source tree, and on a copy with a cycle planted
# (the check must fail there).
set -u
S="${NSCD_SOURCE_DIR:-$(dirname "$0")/../..}"
PY=/usr/bin/python3
fail=0
"$PY" "$S/scripts/check_deps.py" "$S" || { echo "FAIL: the part graph of the source tree"; fail=1; }
T=$(mktemp -d)
mkdir -p "$T/src/scene" "$T/src/sim" "$T/include/nscd/scene" "$T/include/nscd/sim"
echo '#include "nscd/sim/sim.hpp"' > "$T/include/nscd/scene/scene.hpp"
echo '#include "nscd/scene/scene.hpp"' > "$T/include/nscd/sim/sim.hpp"
if "$PY" "$S/scripts/check_deps.py" "$T" > "$T/out" 2>&1; then echo "FAIL: a planted scene <-> sim cycle passed"; cat "$T/out"; fail=1
else grep -q "CYCLE among parts: scene, sim" "$T/out" && echo "ok: a planted cycle is found" || { echo "FAIL: cycle not named"; cat "$T/out"; fail=1; }; fi
rm -rf "$T"
exit $fail
