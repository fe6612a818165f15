#!/usr/bin/env bash
# The main job: set up, build, make the tiny PanopticTrackNet graph, and benchmark it end to end and per op.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup.sh
BUILD_DIR=${MOPT_BUILD_DIR:-build}
OUT=${MOPT_DEMO_OUT:-demo-out}
mkdir -p "$OUT"
graph="$BUILD_DIR/graphs/ptn_tiny_vkitti2.mopt"
if [ ! -f "$graph" ]; then
  mkdir -p "$(dirname "$graph")"
  MOPT_FB_PYTHON="$BUILD_DIR/generated/python" PYTHONPATH=exporter \
    /usr/bin/python3 -m mopt_export --arch tiny --classes vkitti2 --input 375x1242 --random-seed 0 --out "$graph"
fi
"$BUILD_DIR/mopt" inspect "$graph" | tail -n 9
"$BUILD_DIR/mopt" bench "$graph" --threads 2 --runs 20 --per-op --json "$OUT/bench.json" --trace "$OUT/trace.json"
echo "demo: wrote $OUT/bench.json and $OUT/trace.json (open the trace in https://ui.perfetto.dev)"
