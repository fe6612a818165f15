#!/usr/bin/env bash
# The main job: set up and build, generate a held-out synthetic driving sequence, run panoptic tracking on it with
# the shipped model (overlays, label PNGs, a video), evaluate it, and benchmark the model.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup.sh
BUILD_DIR=${MOPT_BUILD_DIR:-build}
OUT=${MOPT_DEMO_OUT:-demo-out}
MODEL=${MOPT_MODEL:-graphs/models/ptn_tiny_vkitti2.mopt}
mopt="$BUILD_DIR/mopt"
[ -f "$MODEL" ] || { echo "demo: the shipped model $MODEL is missing" >&2; exit 1; }

# The model's unpadded input size, from its metadata ("image=HxW").
size=$("$mopt" inspect "$MODEL" | sed -n 's/^input: .* image=\([0-9]*\)x\([0-9]*\)$/\2x\1/p' | head -n 1)
rm -rf "$OUT"
mkdir -p "$OUT"
# Seed 1000 is never used for training data (graphs/models/README.md).
"$mopt" synth --out "$OUT/data" --sequences 1 --frames 40 --seed 1000 --size "$size"
"$mopt" run "$MODEL" --input "$OUT/data/Scene01/clone" --output "$OUT/run" --video "$OUT/mopt.avi" --threads 2
"$mopt" eval --gt "$OUT/data/Scene01/clone" --pred "$OUT/run" --json "$OUT/eval.json"
"$mopt" bench "$MODEL" --threads 2 --runs 20 --min-secs 0 --per-op --json "$OUT/bench.json" --trace "$OUT/trace.json" \
  | sed -n '1,20p'
echo "demo: overlays in $OUT/run/overlay, video $OUT/mopt.avi, metrics $OUT/eval.json, trace $OUT/trace.json"
