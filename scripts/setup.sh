#!/usr/bin/env bash
# Installs what is missing (Debian packages only) and builds mopt into ./build.
set -euo pipefail
cd "$(dirname "$0")/.."

packages=(build-essential cmake ninja-build ccache pkg-config
  libeigen3-dev libflatbuffers-dev flatbuffers-compiler libopencv-dev libjpeg-dev catch2 libcli11-dev nlohmann-json3-dev
  libbenchmark-dev libomp-dev clang clang-format
  python3 python3-numpy python3-pytest python3-flatbuffers python3-torch python3-torchvision python3-onnx python3-distributed
  python3-dev python3-setuptools python3-wheel python3-pip python3-venv pybind11-dev python3-pybind11
  libopenblas0-pthread)
# libopenblas0-pthread: Debian's torch otherwise links the reference BLAS (about 5 GFLOP/s here, OpenBLAS 70+).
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
cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$BUILD_DIR" -j "$JOBS"
