#!/usr/bin/env bash
# Sets everything up, builds, and runs the whole test suite (ctest, 1-4 MPI ranks).
#   ./test.sh [ctest args]             Release build in ./build
#   ./test.sh --sanitize [ctest args]  ASan + UBSan build in ./build-sanitize (Debug, -O2 -g -march=native),
#                                      every test with smaller problems where physics allows;
#                                      any sanitizer report fails its test
#                                      (docs/build-and-run.md, "Sanitizers")
set -euo pipefail
cd "$(dirname "$0")"
if [ "${1:-}" = "--sanitize" ]; then
  shift
  # setup.sh installs what is missing and builds ./build; the sanitizer build only needs the packages.
  NSCD_SETUP_PACKAGES_ONLY=1 ./scripts/setup.sh
  cmake -S . -B build-sanitize -DCMAKE_BUILD_TYPE=Debug -DNSCD_SANITIZE=ON >/dev/null
  cmake --build build-sanitize -j"$(nproc)"
  cd build-sanitize
  # The sanitizer options (ASAN/LSAN/UBSAN_OPTIONS) are in each test's environment (CMakeLists.txt).
  start=$(date +%s)
  rc=0
  ctest --output-on-failure -j2 "$@" || rc=$?
  echo "test.sh --sanitize: ctest took $(( $(date +%s) - start )) s"
  exit $rc
fi
BUILD_TYPE=${BUILD_TYPE:-Release} ./scripts/setup.sh
cd build
ctest --output-on-failure -j2 "$@"
