#!/usr/bin/env bash
# The main job: set up and build, generate a held-out synthetic driving sequence, run panoptic tracking on it with
# the shipped model (overlays, label PNGs, a video), evaluate it, and benchmark the model; then the same for
# LiDAR: a synthetic SemanticKITTI sequence, the shipped LiDAR model, .label files, bird's-eye views, evaluation.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup.sh mopt_cli  # the demo needs the mopt program only; the test command builds the rest
BUILD_DIR=${MOPT_BUILD_DIR:-build}
OUT=${MOPT_DEMO_OUT:-demo-out}
MODEL=${MOPT_MODEL:-graphs/models/ptn_tiny_vkitti2.mopt}
LIDAR_MODEL=${MOPT_LIDAR_MODEL:-graphs/models/ptn_tiny_semantickitti.mopt}
mopt="$BUILD_DIR/mopt"
for m in "$MODEL" "$LIDAR_MODEL"; do
  [ -f "$m" ] || { echo "demo: the shipped model $m is missing" >&2; exit 1; }
done

# The model's unpadded input size, from its metadata ("image=WxH").
size=$("$mopt" inspect "$MODEL" | sed -n 's/^input: .* image=\([0-9]*\)x\([0-9]*\)$/\1x\2/p' | head -n 1)
rm -rf "$OUT"
mkdir -p "$OUT"
# Seed 1000 is never used for training data (graphs/models/README.md).
"$mopt" synth --out "$OUT/data" --sequences 1 --frames 40 --seed 1000 --size "$size"
"$mopt" run "$MODEL" --input "$OUT/data/Scene01/clone" --output "$OUT/run" --video "$OUT/mopt.avi" --threads 2
"$mopt" eval --gt "$OUT/data/Scene01/clone" --pred "$OUT/run" --json "$OUT/eval.json"
# The latency, the ten first rows of the per-op table and the summary by op type (every node: bench.json).
"$mopt" bench "$MODEL" --threads 2 --runs 20 --min-secs 0 --per-op --json "$OUT/bench.json" --trace "$OUT/trace.json" \
  | sed -n '1,/^peak_rss_mb/p; /^per-op profile/,+12p; /^summary by op type/,$p'
echo "demo: overlays in $OUT/run/overlay, video $OUT/mopt.avi, metrics $OUT/eval.json, trace $OUT/trace.json"

# LiDAR: seed 1000 is never used for the LiDAR model's training data either (graphs/models/README.md).
echo
echo "demo: LiDAR"
"$mopt" synth --lidar --out "$OUT/lidar-data" --sequences 1 --frames 30 --seed 1000
"$mopt" run "$LIDAR_MODEL" --input "$OUT/lidar-data/sequences/00" --output "$OUT/lidar-run" \
  --video "$OUT/lidar-bev.avi" --threads 2
"$mopt" eval --gt "$OUT/lidar-data/sequences" --pred "$OUT/lidar-run/sequences" --json "$OUT/lidar-eval.json"
echo "demo: LiDAR labels in $OUT/lidar-run/sequences/00/predictions, bird's-eye views in" \
  "$OUT/lidar-run/sequences/00/bev, video $OUT/lidar-bev.avi, metrics $OUT/lidar-eval.json"
