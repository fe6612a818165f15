// libFuzzer target: a byte string that loads as a graph is also run once, on a seeded input, with
// the scalar kernels (the SIMD files are not instrumented in the fuzz build). Loading and running
// may throw mopt::Error; a crash, a hang, a sanitizer report or an allocation over the fuzzer's
// limit is a bug. Weights are not verified, so mutated weights (NaN, inf, huge values) reach the
// kernels. Built with -DMOPT_FUZZ=ON and clang (scripts/fuzz_execute.sh).
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <numeric>
#include <random>
#include <utility>
#include <vector>

#include "core/exec/model_state.h"
#include "mopt/error.h"
#include "mopt/model.h"
#include "mopt/session.h"
#include "mopt_generated.h"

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

bool verifies(const uint8_t* data, size_t size) {
  flatbuffers::Verifier verifier(data, size);
  return size >= 8 && mopt::fb::VerifyGraphBuffer(verifier);
}

// Byte ranges of the weight buffers of a graph that verifies.
std::vector<std::pair<size_t, size_t>> weight_ranges(const uint8_t* data) {
  std::vector<std::pair<size_t, size_t>> ranges;
  const auto* buffers = mopt::fb::GetGraph(data)->buffers();
  if (!buffers) return ranges;
  for (const auto* b : *buffers)
    if (b && b->data() && b->data()->size())
      ranges.emplace_back(b->data()->Data() - data, b->data()->Data() - data + b->data()->size());
  return ranges;
}

bool in_ranges(size_t offset, const std::vector<std::pair<size_t, size_t>>& ranges) {
  for (const auto& r : ranges)
    if (offset >= r.first && offset < r.second) return true;
  return false;
}

// Overwrites one aligned scalar of a graph that verifies with a value chosen to break arithmetic
// (limits, zero, NaN, infinities, huge and tiny floats), retrying until the result still verifies:
// the value then reaches validation and the kernels instead of stopping at the FlatBuffers check.
// Half the picks land outside the weights (attributes, shapes, tables: a few kilobytes of a file
// that is mostly weights); most of those are refused by validation, while a changed weight always
// loads and runs, with NaN, inf or huge values flowing through the kernels. Returns false if no try
// kept the graph valid.
bool overwrite_scalar(uint8_t* data, size_t size, std::mt19937& rng) {
  static const uint32_t k32[] = {0u,          1u,          2u,          3u,          0xffffffffu,
                                 0x7fffffffu, 0x80000000u, 46341u,      65535u,      65536u,
                                 0x7fc00000u, 0x7f800000u, 0xff800000u, 0x7f7fffffu, 0x00800000u,
                                 0xbf800000u, 0x3f800000u, 0x49742400u, 0x00000001u, 0x3dcccccdu};
  static const uint64_t k64[] = {
      0u, 1u, ~0ull, 0x7fffffffffffffffull, 0x8000000000000000ull, 0x100000000ull, 46341u};
  const auto weights = weight_ranges(data);
  for (int attempt = 0; attempt < 16; ++attempt) {
    const int widths[] = {1, 4, 4, 4, 8};
    const size_t width = static_cast<size_t>(widths[rng() % 5]);
    const bool want_weight = rng() % 2 == 0 && !weights.empty();
    size_t offset = 0;
    for (int pick = 0; pick < 64; ++pick) {
      offset = (rng() % (size - width + 1)) / width * width;
      if (weights.empty() || in_ranges(offset, weights) == want_weight) break;
    }
    uint8_t saved[8];
    std::memcpy(saved, data + offset, width);
    if (width == 1) {
      data[offset] = static_cast<uint8_t>(rng() % 3 == 0 ? 0xff : rng());
    } else if (width == 4) {
      const uint32_t v = rng() % 4 == 0 ? static_cast<uint32_t>(rng()) : k32[rng() % 20];
      std::memcpy(data + offset, &v, 4);
    } else {
      const uint64_t v = k64[rng() % 7];
      std::memcpy(data + offset, &v, 8);
    }
    if (verifies(data, size)) return true;
    std::memcpy(data + offset, saved, width);
  }
  return false;
}

}  // namespace

// Seven mutations in eight of a graph that verifies overwrite one scalar in place (see
// overwrite_scalar); the others, and those of inputs that do not verify, are
// libFuzzer's own, which insert, erase and cross over bytes and mostly give graphs that fail
// FlatBuffers verification. libFuzzer stacks up to -mutate_depth (5) mutations per input, so a
// larger share of its own would leave few inputs that load.
extern "C" size_t LLVMFuzzerMutate(uint8_t* data, size_t size, size_t max_size);
extern "C" size_t LLVMFuzzerCustomMutator(uint8_t* data, size_t size, size_t max_size,
                                          unsigned int seed) {
  std::mt19937 rng(seed);
  if (rng() % 8 == 0 || !verifies(data, size) || !overwrite_scalar(data, size, rng))
    return LLVMFuzzerMutate(data, size, max_size);
  return size;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  mopt::LoadOptions lo;
  lo.isa = "scalar";
  lo.verify_weights = false;
  std::shared_ptr<const mopt::Model> model;
  static const bool registered = std::atexit(print_counts) == 0;
  (void)registered;
  try {
    model = mopt::Model::load_from_memory(data, size, "fuzz.mopt", lo);
  } catch (const mopt::Error& e) {
    static const bool verbose = std::getenv("MOPT_FUZZ_VERBOSE") != nullptr;
    if (verbose) std::fprintf(stderr, "fuzz_execute: not loaded: %s\n", e.what());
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
    if (++g_run % 100 == 0) print_counts();  // an interrupted run skips atexit
    session.run();
  } catch (const mopt::Error&) {
    ++g_run_errors;
  }
  return 0;
}
