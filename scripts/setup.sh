#!/usr/bin/env bash
# Installs the Debian packages the build, the tests and the plotting scripts need
# (only the missing ones), then configures and builds nscd in ./build.
set -euo pipefail
cd "$(dirname "$0")/.."
PKGS="petsc-dev libmetis-dev libhdf5-openmpi-dev libeigen3-dev libopenmpi-dev openmpi-bin
libgtest-dev pkg-config python3-matplotlib python3-numpy python3-scipy python3-h5py hdf5-tools bc cmake g++ make"
missing=""
for p in $PKGS; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing="$missing $p"
done
if [ -n "$missing" ]; then
  echo "nscd setup: installing$missing"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y --no-install-recommends $missing
fi
[ -n "${NSCD_SETUP_PACKAGES_ONLY:-}" ] && exit 0
BUILD_TYPE=${BUILD_TYPE:-Release}
cmake -S . -B build -DCMAKE_BUILD_TYPE="$BUILD_TYPE" >/dev/null
cmake --build build -j"$(nproc)"
