#!/usr/bin/env bash
# Threads under load: `mopt bench --threads 2` against `--threads 1`, on the idle machine and while one
# competing CPU-bound program (another mopt bench on every core) shares it, with mopt's spin count (the
# default) and with libgomp's own (GOMP_SPINCOUNT=300000). Passes when, with mopt's default, 2 threads under
# load take at most 1.3x the 1-thread time, and the idle 2-thread time is within 10 % of libgomp's own.
# Medians of three alternating rounds; about 2 minutes.
# usage: benchmarks/under_load.sh [MODEL] [BUILD_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
model=${1:-graphs/models/ptn_tiny_vkitti2.mopt}
mopt=${2:-build}/mopt
median() {  # ENV THREADS
  env $1 "$mopt" bench "$model" --threads "$2" --runs 20 --min-secs 2 --max-secs 20 | awk '/^median_ms:/ {print $2}'
}
declare -A t
for load in idle loaded; do
  hog=""
  if [ $load = loaded ]; then
    GOMP_SPINCOUNT=300000 "$mopt" bench "$model" --threads "$(nproc)" --runs 100000000 --min-secs 3600 \
      --max-secs 3600 >/dev/null 2>&1 &
    hog=$!
    sleep 2
  fi
  # Three alternating rounds, the median of each: this VM's 2-thread time jumps between two levels from one
  # process to the next, so back-to-back runs of one setting would compare levels, not settings.
  for round in 1 2 3; do
    for spin in mopt libgomp; do
      envs="MOPT_UNDER_LOAD=1"
      [ $spin = libgomp ] && envs="GOMP_SPINCOUNT=300000"
      for threads in 2 1; do
        t[$load,$spin,$threads]="${t[$load,$spin,$threads]:-} $(median "$envs" $threads)"
      done
    done
  done
  for k in "${!t[@]}"; do
    case $k in $load,*) t[$k]=$(echo ${t[$k]} | tr ' ' '\n' | sort -g | sed -n 2p) ;; esac
  done
  [ -n "$hog" ] && kill "$hog" && wait "$hog" 2>/dev/null || true
done
echo "mopt bench medians (ms), $model, $(lscpu | sed -n 's/^Model name: *//p'), $(nproc) cores, $(date -u +%F)"
printf '%-22s %12s %12s %12s %12s\n' "spin count" "idle 2 thr" "idle 1 thr" "loaded 2 thr" "loaded 1 thr"
for spin in mopt libgomp; do
  name="mopt default (1000)"; [ $spin = libgomp ] && name="libgomp's (300000)"
  printf '%-22s %12s %12s %12s %12s\n' "$name" "${t[idle,$spin,2]}" "${t[idle,$spin,1]}" "${t[loaded,$spin,2]}" \
    "${t[loaded,$spin,1]}"
done
ok=$(awk -v l2="${t[loaded,mopt,2]}" -v l1="${t[loaded,mopt,1]}" -v i2="${t[idle,mopt,2]}" -v g2="${t[idle,libgomp,2]}" \
  'BEGIN { print (l2 <= 1.3 * l1 && i2 <= 1.1 * g2) ? "yes" : "no" }')
echo "under load 2 threads / 1 thread: $(awk -v a="${t[loaded,mopt,2]}" -v b="${t[loaded,mopt,1]}" 'BEGIN{printf "%.2f", a/b}') (limit 1.3); idle 2 threads against libgomp's spin: $(awk -v a="${t[idle,mopt,2]}" -v b="${t[idle,libgomp,2]}" 'BEGIN{printf "%.2f", a/b}') (limit 1.1)"
[ "$ok" = yes ] && echo "under_load: PASS" || { echo "under_load: FAIL"; exit 1; }
