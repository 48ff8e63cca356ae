#!/usr/bin/env bash
# Sets everything up, builds, and runs the default scene (a 511-disk shear cell, short run).
# Extra arguments are passed to nscd-sim (PETSc options, e.g. -cd_scene chain -cd_n 64).
set -euo pipefail
cd "$(dirname "$0")"
./scripts/setup.sh
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
NP=${NP:-1}
OUT=${OUT:-out/default}
mkdir -p "$OUT"
mpiexec -n "$NP" --oversubscribe ./build/nscd-sim -cd_scene shear -cd_n 511 -cd_steps 2000 \
  -cd_output "$OUT/shear" -cd_output_every 500 -cd_summary "$OUT/summary.json" "$@"
/usr/bin/python3 runs/plot_snapshot.py "$OUT/shear.h5" -o "$OUT/shear.png"
echo "nscd: output in $OUT/ (shear.h5 + shear.xdmf for ParaView, shear.csv, summary.json)"
echo "nscd: picture  $OUT/shear.png"
