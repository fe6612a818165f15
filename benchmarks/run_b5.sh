#!/usr/bin/env bash
# Builds the B5 benchmark graph (if needed) and benchmarks it with 2 threads: end to end and per op.
# usage: benchmarks/run_b5.sh [BUILD_DIR] [OUT_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build}
out=${2:-$build/bench-b5}
mkdir -p "$out"
cmake --build "$build" --target mopt_graph_b5 mopt_cli
graph="$build/graphs/ptn_b5_384x1248.mopt"
"$build/mopt" inspect "$graph" | tail -n 9
"$build/mopt" bench "$graph" --threads 2 --runs 10 --min-secs 0 --per-op --per-op-runs 3 \
  --json "$out/b5.json" --csv "$out/b5_per_op.csv" --trace "$out/b5_trace.json" | tee "$out/b5.txt"
