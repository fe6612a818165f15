#!/usr/bin/env bash
# Builds the B5 LiDAR benchmark graph (5 x 64 x 2048, seeded random weights) if needed and benchmarks it with
# 2 threads, end to end and per op; then the LiDAR host path (projection, kNN, fusion + tracking).
# usage: benchmarks/run_b5_lidar.sh [BUILD_DIR] [OUT_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build}
out=${2:-$build/bench-b5-lidar}
mkdir -p "$out"
cmake --build "$build" --target mopt_graph_b5_lidar mopt_cli bench_lidar
graph="$build/graphs/ptn_b5_lidar_64x2048.mopt"
"$build/mopt" inspect "$graph" | tail -n 9
"$build/mopt" bench "$graph" --threads 2 --runs 10 --min-secs 0 --per-op --per-op-runs 3 \
  --json "$out/b5_lidar.json" --csv "$out/b5_lidar_per_op.csv" | tee "$out/b5_lidar.txt"
"$build/benchmarks/bench_lidar" --benchmark_repetitions=5 --benchmark_report_aggregates_only=true \
  | tee "$out/bench_lidar.txt"
