#!/usr/bin/env bash
# Sets everything up, builds, and runs the whole test suite (ctest, 1-4 MPI ranks).
set -euo pipefail
cd "$(dirname "$0")"
BUILD_TYPE=${BUILD_TYPE:-Release} ./scripts/setup.sh
cd build
ctest --output-on-failure -j2 "$@"
