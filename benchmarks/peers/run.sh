#!/usr/bin/env bash
# mopt against ONNX Runtime and PyTorch on B5, alternately in one sitting (benchmarks/peers/peers.py).
# Not part of CI. usage: benchmarks/peers/run.sh [peers.py options: --graphs camera,lidar --rounds 5 --isa avx2 ...]
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ ! -d benchmarks/peers/node_modules/onnxruntime-node ]; then
  command -v npm >/dev/null || { echo "run.sh: npm is needed (apt-get install npm)" >&2; exit 1; }
  # --ignore-scripts: the package's install script downloads from a host that cannot be reached; the CPU
  # binaries ship inside the package.
  (cd benchmarks/peers && npm install --ignore-scripts --no-audit --no-fund --no-package-lock >/dev/null)
fi
echo "onnxruntime-node $(node -p 'require("./benchmarks/peers/node_modules/onnxruntime-node/package.json").version')"
cmake --build "${MOPT_BUILD_DIR:-build}" --target mopt_cli >/dev/null
exec /usr/bin/python3 benchmarks/peers/peers.py --mopt "${MOPT_BUILD_DIR:-build}/mopt" \
  --work "${MOPT_BUILD_DIR:-build}/peers" "$@"
