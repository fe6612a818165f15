#!/usr/bin/env bash
# Sanitizers in one command.
#   asan: AddressSanitizer + UBSan (GCC) over the ctest suite except the `slow` and `python` labels and the
#         install test (its example project is built without the sanitizer flags); LSan on, with
#         tests/sanitizers/lsan.supp for third-party leaks.
#   tsan: ThreadSanitizer (clang, LLVM's OpenMP with its Archer tool so that OpenMP's own synchronisation is
#         understood, tests/sanitizers/tsan.supp for libomp's uninstrumented internals) over the tests that run
#         sessions, pipelines and writers concurrently, kernel threads on.
# usage: scripts/sanitize.sh asan|tsan|all [BUILD_ROOT] [extra ctest arguments, e.g. -R kernel]
set -euo pipefail
cd "$(dirname "$0")/.."
what=${1:-all}
root=${2:-build-san}
shift $(( $# > 2 ? 2 : $# ))
jobs=${MOPT_JOBS:-$(nproc)}
common=(-G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DMOPT_BUILD_BENCHMARKS=OFF)

if [ "$what" = asan ] || [ "$what" = all ]; then
  san="-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer"
  cmake -S . -B "$root/asan" "${common[@]}" -DCMAKE_CXX_FLAGS="$san" -DCMAKE_C_FLAGS="$san" \
    -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=address,undefined" >/dev/null
  cmake --build "$root/asan" -j "$jobs"
  # LSan needs the slow unwinder to see through the uninstrumented OpenCV frames that the suppressions name;
  # OpenCV's GStreamer back-end leaks from plugins it loads and unloads again (no module to name), and the tests
  # that open videos do not need it (OpenCV falls back to its other back-ends).
  OPENCV_VIDEOIO_PRIORITY_GSTREAMER=0 ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 \
  LSAN_OPTIONS="suppressions=$PWD/tests/sanitizers/lsan.supp:print_suppressions=0:fast_unwind_on_malloc=0" \
  UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
    ctest --test-dir "$root/asan" -LE 'slow|python' -E '^install' -j "$jobs" --output-on-failure "$@"
fi

if [ "$what" = tsan ] || [ "$what" = all ]; then
  archer=$(ls /usr/lib/llvm-*/lib/libarcher.so 2>/dev/null | head -1)
  [ -n "$archer" ] || { echo "sanitize.sh: libarcher.so not found (Debian: libomp-dev)" >&2; exit 2; }
  san="-fsanitize=thread -fno-omit-frame-pointer"
  cmake -S . -B "$root/tsan" "${common[@]}" -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ \
    -DCMAKE_CXX_FLAGS="$san" -DCMAKE_C_FLAGS="$san" -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=thread" >/dev/null
  cmake --build "$root/tsan" -j "$jobs" --target test_exec_session test_io_atomic_file test_pipeline_run
  OMP_TOOL_LIBRARIES="$archer" \
  TSAN_OPTIONS="halt_on_error=1:second_deadlock_stack=1:suppressions=$PWD/tests/sanitizers/tsan.supp" \
    ctest --test-dir "$root/tsan" -R '^(test_exec_session|test_io_atomic_file|test_pipeline_run)' \
    -j 1 --output-on-failure "$@"
fi
