#!/usr/bin/env bash
# The shear rheology of issue 15: mu_eff(I) and nu(I) over Table 5.1's sets 1, 2 and 4.
#
#   runs/rheology/run.sh [DEADLINE [STOP]]      (UTC HH:MM: no new chunk after DEADLINE,
#                                                running chunks killed and discarded at STOP)
#
# JOBS=N: chunks at a time (default 2).
# Runs the points of plan.txt (lines "SET V T_TARGET", in stages; edit it to extend a
# point: the driver re-reads it) in chunks of SETS[s]["chunk_t"] time units, two at a time,
# each with nice -n 19 on one rank; every chunk restarts from the last snapshot of the one
# before (work/setS/V<V>/cNNN.h5, bit for bit), so a run killed anywhere resumes from its
# last complete chunk; restart/ (committed, `rheo.py save`) carries the last chunks to the
# next checkout. Then gathers data/ (1-time-unit series, chunk averages), points.csv,
# fits.json and the figures. Prepares each set once (thesis 5.2, walls at rest: every V
# starts from the same packing, the walls ramped to V over min(100, max(10, 20 V))).
# Build first: cmake -S . -B build -DCMAKE_BUILD_TYPE=Release && cmake --build build -j2
#
# Gracefully stop a running driver (finish the running chunks, launch nothing more):
#   touch runs/rheology/work/STOP      (remove it before the next run)
set -eu
cd "$(dirname "$0")"
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
args=(-j "${JOBS:-2}")
[ $# -ge 1 ] && args+=(--deadline "$1")
[ $# -ge 2 ] && args+=(--stop "$2")
/usr/bin/python3 rheo.py run "${args[@]}"
/usr/bin/python3 rheo.py status
/usr/bin/python3 rheo.py gather
/usr/bin/python3 rheo.py save     # restart/: commit it, so that the next session continues
