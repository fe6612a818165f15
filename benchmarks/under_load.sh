#!/usr/bin/env bash
# Threads under load: `mopt bench --threads 2` against `--threads 1`, on the idle machine and while one
# competing CPU-bound program (another mopt bench on every core) shares it, with the thread pool's default
# spin budget (50 us, then sleep) and with a long one (--spin-us 300000: waiting threads hold their core, as
# libgomp's default did). Passes when, with the default, 2 threads under load take at most 1.3x the 1-thread
# time, and the idle 2-thread time is within 10 % of the long spin's (the short spin costs no idle speed).
# Medians of three alternating rounds; about 2 minutes.
# usage: benchmarks/under_load.sh [MODEL] [BUILD_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
model=${1:-graphs/models/ptn_tiny_vkitti2.mopt}
mopt=${2:-build}/mopt
median() {  # SPIN_US THREADS
  "$mopt" bench "$model" --spin-us "$1" --threads "$2" --runs 20 --min-secs 2 --max-secs 20 |
    awk '/^median_ms:/ {print $2}'
}
declare -A t
for load in idle loaded; do
  hog=""
  if [ $load = loaded ]; then
    "$mopt" bench "$model" --spin-us 300000 --threads "$(nproc)" --runs 100000000 --min-secs 3600 \
      --max-secs 3600 >/dev/null 2>&1 &
    hog=$!
    sleep 2
  fi
  # Three alternating rounds, the median of each: this VM's 2-thread time jumps between two levels from one
  # process to the next, so back-to-back runs of one setting would compare levels, not settings.
  for round in 1 2 3; do
    for spin in default long; do
      us=50
      [ $spin = long ] && us=300000
      for threads in 2 1; do
        t[$load,$spin,$threads]="${t[$load,$spin,$threads]:-} $(median $us $threads)"
      done
    done
  done
  for k in "${!t[@]}"; do
    case $k in $load,*) t[$k]=$(echo ${t[$k]} | tr ' ' '\n' | sort -g | sed -n 2p) ;; esac
  done
  [ -n "$hog" ] && kill "$hog" && wait "$hog" 2>/dev/null || true
done
echo "mopt bench medians (ms), $model, $(lscpu | sed -n 's/^Model name: *//p'), $(nproc) cores, $(date -u +%F)"
printf '%-22s %12s %12s %12s %12s\n' "spin" "idle 2 thr" "idle 1 thr" "loaded 2 thr" "loaded 1 thr"
for spin in default long; do
  name="default (50 us)"; [ $spin = long ] && name="long (300000 us)"
  printf '%-22s %12s %12s %12s %12s\n' "$name" "${t[idle,$spin,2]}" "${t[idle,$spin,1]}" "${t[loaded,$spin,2]}" \
    "${t[loaded,$spin,1]}"
done
ok=$(awk -v l2="${t[loaded,default,2]}" -v l1="${t[loaded,default,1]}" -v i2="${t[idle,default,2]}" -v g2="${t[idle,long,2]}" \
  'BEGIN { print (l2 <= 1.3 * l1 && i2 <= 1.1 * g2) ? "yes" : "no" }')
echo "under load 2 threads / 1 thread: $(awk -v a="${t[loaded,default,2]}" -v b="${t[loaded,default,1]}" 'BEGIN{printf "%.2f", a/b}') (limit 1.3); idle 2 threads against the long spin: $(awk -v a="${t[idle,default,2]}" -v b="${t[idle,long,2]}" 'BEGIN{printf "%.2f", a/b}') (limit 1.1)"
[ "$ok" = yes ] && echo "under_load: PASS" || { echo "under_load: FAIL"; exit 1; }
