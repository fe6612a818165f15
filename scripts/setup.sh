#!/usr/bin/env bash
# Installs what is missing (Debian packages only) and builds mopt into ./build.
#   scripts/setup.sh              everything: every package, every target (the test command)
#   scripts/setup.sh mopt_cli     only what that target needs (the demo: the mopt program)
set -euo pipefail
cd "$(dirname "$0")/.."

# What the mopt program needs to build.
packages=(build-essential cmake ninja-build ccache pkg-config python3
  libeigen3-dev libflatbuffers-dev flatbuffers-compiler libopencv-dev libjpeg-dev libcli11-dev nlohmann-json3-dev)
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  # The tests, benchmarks, fuzzers, format check, exporter, training, Dask runner and Python module.
  packages+=(catch2 libbenchmark-dev libomp-dev clang clang-format
    python3-numpy python3-pytest python3-flatbuffers python3-torch python3-torchvision python3-onnx python3-distributed
    python3-dev python3-setuptools python3-wheel python3-pip python3-venv pybind11-dev python3-pybind11
    libopenblas0-pthread)
  # libopenblas0-pthread: Debian's torch otherwise links the reference BLAS (about 5 GFLOP/s here, OpenBLAS 70+).
fi
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing ${missing[*]}"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y --no-install-recommends "${missing[@]}"
fi

BUILD_DIR=${MOPT_BUILD_DIR:-build}
JOBS=${MOPT_JOBS:-$(nproc)}
if [ ${#targets[@]} -eq 0 ]; then
  cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Release -DMOPT_BUILD_TESTS=ON -DMOPT_BUILD_BENCHMARKS=ON \
    >/dev/null
  cmake --build "$BUILD_DIR" -j "$JOBS"
else
  # Tests and benchmarks need packages this set leaves out; the full setup turns them on again.
  cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Release -DMOPT_BUILD_TESTS=OFF -DMOPT_BUILD_BENCHMARKS=OFF \
    >/dev/null
  cmake --build "$BUILD_DIR" -j "$JOBS" --target "${targets[@]}"
fi
