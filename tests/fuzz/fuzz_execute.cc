// libFuzzer target: a byte string that loads as a graph is also run once, on a seeded input, with
// the scalar kernels (the SIMD files are not instrumented in the fuzz build). Loading and running
// may throw mopt::Error; a crash, a hang, a sanitizer report or an allocation over the fuzzer's
// limit is a bug. Weights are not verified, so mutated weights (NaN, inf, huge values) reach the
// kernels. Built with -DMOPT_FUZZ=ON and clang (scripts/fuzz_execute.sh).
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <numeric>

#include "exec/model_state.h"
#include "mopt/error.h"
#include "mopt/model.h"
#include "mopt/session.h"

namespace {

// The harness's own budget per input, so that the fuzzer spends its time on many graphs rather
// than on a few expensive ones; graphs above it are loaded but not run.
constexpr size_t kMaxArenaBytes = size_t{512} << 20;
constexpr double kMaxFlops = 2e9;

// What the inputs did, printed at exit (the target counts executed graphs, not inputs).
long g_loaded = 0, g_run = 0, g_run_errors = 0;

void print_counts() {
  std::fprintf(stderr,
               "fuzz_execute: %ld inputs loaded, %ld graphs run (%ld of them threw mopt::Error)\n",
               g_loaded, g_run, g_run_errors);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  mopt::LoadOptions lo;
  lo.isa = "scalar";
  lo.verify_weights = false;
  std::shared_ptr<const mopt::Model> model;
  static const bool registered = std::atexit(print_counts) == 0;
  (void)registered;
  try {
    model = mopt::Model::load_from_memory(data, size, "fuzz.mopt", lo);
  } catch (const mopt::Error&) {
    return 0;
  }
  ++g_loaded;
  const auto& flops = model_state(*model).node_flops;
  if (model->arena_bytes() > kMaxArenaBytes ||
      std::accumulate(flops.begin(), flops.end(), 0.0) > kMaxFlops)
    return 0;
  try {
    mopt::SessionOptions so;
    so.num_threads = 1;
    mopt::Session session(model, so);
    uint32_t state = 12345;  // the same input for every graph: a crash reproduces from its bytes
    for (const mopt::InputInfo& in : model->info().inputs) {
      float* x = session.input_data(in.name);
      const int64_t n = session.input(in.name).num_elements();
      for (int64_t i = 0; i < n; ++i) {
        state = state * 1664525u + 1013904223u;
        x[i] = static_cast<float>(state >> 8) * (4.0f / 16777216.0f) - 2.0f;
      }
    }
    ++g_run;
    session.run();
  } catch (const mopt::Error&) {
    ++g_run_errors;
  }
  return 0;
}
