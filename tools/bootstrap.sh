#!/usr/bin/env bash
# conetrack bootstrap: install Debian 12 packages, build, and run.
#
#   tools/bootstrap.sh demo   # the daemon on the embedded simulated six-camera rig
#   tools/bootstrap.sh test   # the whole test suite (ctest), as CI runs it
#   tools/bootstrap.sh build  # install and build only
#
# Run as root on Debian 12 (apt-get is used only for packages that are missing).
# BUILD_DIR (default: build) and JOBS (default: nproc) may be set.
# The build is for the machine it runs on: CONETRACK_ARCH=x86-64-v3 (AVX2 + FMA) when the CPU has it (the dynamic
# loader's glibc-hwcaps list says so), else the portable baseline. Setting CONETRACK_ARCH overrides that
# (CONETRACK_ARCH= for the portable build, e.g. for binaries copied to other PCs).
set -euo pipefail
cd "$(dirname "$0")/.."
mode="${1:-demo}"
BUILD_DIR="${BUILD_DIR:-build}"
JOBS="${JOBS:-$(nproc)}"

PACKAGES=(
  build-essential cmake ninja-build pkg-config git
  libeigen3-dev libopencv-dev libceres-dev nlohmann-json3-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  libaravis-dev aravis-tools libusb-1.0-0-dev libgpiod-dev libdc1394-dev
  libsystemd-dev systemd iproute2 opencv-doc libyaml-cpp-dev
)

missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ "${#missing[@]}" -gt 0 ]; then
  echo "bootstrap: installing ${missing[*]}"
  if [ "$(id -u)" -ne 0 ]; then
    echo "bootstrap: missing packages and not root; run as root or install: ${missing[*]}" >&2
    exit 1
  fi
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -q
  apt-get install -y -q --no-install-recommends "${missing[@]}"
fi

# x86-64-v3: 05_04's tracking took x0.84 of the portable build's time, with the same figures to the printed precision
# (tracker/BENCHMARKS.md AI2).
if [ -z "${CONETRACK_ARCH+set}" ]; then
  CONETRACK_ARCH=""
  loader=/lib64/ld-linux-x86-64.so.2
  hwcaps=""
  [ -x "$loader" ] && hwcaps=$("$loader" --help 2>/dev/null || true)
  if grep -q "x86-64-v3 (supported" <<< "$hwcaps"; then
    CONETRACK_ARCH=x86-64-v3
  fi
fi
echo "bootstrap: configuring and building in $BUILD_DIR ($JOBS jobs, CPU target: ${CONETRACK_ARCH:-portable})"
cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCONETRACK_ARCH="$CONETRACK_ARCH" >/dev/null
cmake --build "$BUILD_DIR" -j "$JOBS"

case "$mode" in
  build) ;;
  test)
    cd "$BUILD_DIR"
    # --repeat until-pass:2 runs a failed test once more. The fake GigE camera
    # test depends on real-time scheduling of Aravis's fake cameras on a small
    # host and fails now and then (drivers/README.md); a real fault fails twice.
    ctest --output-on-failure -j "$JOBS" --timeout 900 --repeat until-pass:2
    ;;
  demo)
    if [ -x "$BUILD_DIR/daemon/conetrackd" ]; then
      exec "$BUILD_DIR/daemon/conetrackd" --frames 300
    else
      exec "$BUILD_DIR/tools/conetrack" eval --frames 150 --report out/demo
    fi
    ;;
  *) echo "usage: tools/bootstrap.sh demo|test|build" >&2; exit 2 ;;
esac
