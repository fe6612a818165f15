#!/usr/bin/env bash
# Sets up, builds and runs every test (C++ through ctest; the Python tests are ctest tests too).
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup.sh
BUILD_DIR=${MOPT_BUILD_DIR:-build}
cd "$BUILD_DIR"
ctest --output-on-failure -j "${MOPT_JOBS:-$(nproc)}"
