#!/usr/bin/env bash
# Builds a libFuzzer target with clang (AddressSanitizer + UBSan) and runs it for a bounded time.
# usage: scripts/fuzz.sh loader|execute [SECONDS] [BUILD_DIR]
#   loader:  any byte string either loads as a graph or gives mopt::Error (seeds: tests/fixtures/fuzz)
#   execute: a graph that loads is also run once on a seeded input with the scalar kernels (seeds: the
#            fixture graphs, and a tiny LiDAR graph from the exporter when it can run)
set -euo pipefail
cd "$(dirname "$0")/.."
usage="usage: scripts/fuzz.sh loader|execute [SECONDS] [BUILD_DIR]"
target=${1:?$usage}
case $target in
  loader | execute) ;;
  *) echo "fuzz.sh: unknown target '$target'; $usage" >&2; exit 2 ;;
esac
secs=${2:-60}
dir=${3:-build-fuzz}
cmake -S . -B "$dir" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ \
  -DMOPT_FUZZ=ON -DMOPT_BUILD_TESTS=OFF -DMOPT_BUILD_BENCHMARKS=OFF >/dev/null
cmake --build "$dir" --target "fuzz_$target" -j "${MOPT_JOBS:-$(nproc)}"
mkdir -p "$dir/corpus_$target"
corpus=$(cd "$dir/corpus_$target" && pwd)
cp tests/fixtures/fuzz/*.mopt tests/fixtures/fuzz/regressions/* "$corpus/"
if [ "$target" = execute ]; then
  # Small graphs run fast under ASan (camera 64x32 about 0.1 s, LiDAR 64x32 about 0.3 s), so the
  # fuzzer executes many; the committed 120x60 fixture keeps the larger shapes in the corpus.
  cp tests/fixtures/tiny/graph.mopt "$corpus/tiny_camera_120x60.mopt"
  if /usr/bin/python3 -c 'import torch' 2>/dev/null; then
    for spec in "vkitti2 64x32 5" "semantickitti 64x32 10"; do
      set -- $spec
      seed="$corpus/tiny_$1_$2.mopt"
      [ -f "$seed" ] || (cd exporter && PYTHONPATH=. /usr/bin/python3 -m mopt_export --arch tiny --classes "$1" \
        --size "$2" --max-det "$3" --random-seed 0 --out "$seed") >/dev/null
    done
  fi
fi
# -rss_limit_mb and -malloc_limit_mb bound memory (a graph may declare huge buffers); -timeout flags a hang.
# -max_len above the 1.3 MB graph seeds (libFuzzer's default stops at 1 MB, which cuts them).
"$dir/fuzz_$target" -max_total_time="$secs" -timeout=10 -rss_limit_mb=4096 -malloc_limit_mb=4096 \
  -max_len=2000000 -artifact_prefix="$dir/" \
  -print_final_stats=1 "$corpus"
