#!/usr/bin/env bash
# Builds the loader fuzz target with clang (libFuzzer + AddressSanitizer) and runs it for a bounded time.
# usage: scripts/fuzz_loader.sh [SECONDS] [BUILD_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
secs=${1:-60}
dir=${2:-build-fuzz}
cmake -S . -B "$dir" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ \
  -DMOPT_FUZZ=ON -DMOPT_BUILD_TESTS=OFF -DMOPT_BUILD_BENCHMARKS=OFF >/dev/null
cmake --build "$dir" --target fuzz_loader -j "${MOPT_JOBS:-$(nproc)}"
corpus="$dir/fuzz_corpus"
mkdir -p "$corpus"
cp tests/fixtures/fuzz/*.mopt "$corpus/"
# -rss_limit_mb bounds a graph that declares huge buffers; -timeout flags a hang.
"$dir/fuzz_loader" -max_total_time="$secs" -timeout=10 -rss_limit_mb=4096 -print_final_stats=1 "$corpus"
