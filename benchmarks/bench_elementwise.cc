// Memory-bound dense-op micro-benchmarks (Google Benchmark), reported as GB/s of bytes read +
// written:
//   * resize/bilinear_128ch_24x78_to_96x312/<isa>: the semantic head's x4 upsample of a 128-ch map;
//   * concat/4x128ch_96x312/<isa>: the semantic head's channel concat (4 x 128 -> 512);
//   * batch_norm_leaky/96x312x240/<isa>: BatchNorm (iABN) + LeakyReLU over a 96x312x240 map;
//   * sigmoid/96x312x240/<isa>: the vector-exp sigmoid on the same map;
//   * memcpy/<bytes>: a plain copy of the BN map's size, the machine's practical ceiling.
// "reference" rows run the plain single-threaded oracle for comparison.
// Run: build/benchmarks/bench_elementwise [--benchmark_filter=...]   (MOPT_BENCH_THREADS, default
// 2)
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <string>
#include <tuple>
#include <vector>

#include "kernels/cpu/activations.h"
#include "kernels/cpu/batch_norm.h"
#include "kernels/cpu/concat.h"
#include "kernels/cpu/resize.h"
#include "kernels/isa.h"
#include "kernels/reference/activations.h"
#include "kernels/reference/batch_norm.h"
#include "kernels/reference/concat.h"
#include "kernels/reference/resize.h"

using namespace mopt;
using kernels::Isa;

namespace {

int threads() {
  const char* env = std::getenv("MOPT_BENCH_THREADS");
  return env && *env ? std::max(1, std::atoi(env)) : 2;
}

std::vector<float> filled(size_t n, float seed) {
  std::vector<float> v(n);
  for (size_t i = 0; i < n; ++i) v[i] = seed + static_cast<float>(i % 1013) * 1e-3f - 0.5f;
  return v;
}

void report(benchmark::State& state, double bytes_per_iter) {
  state.SetBytesProcessed(
      static_cast<int64_t>(bytes_per_iter * static_cast<double>(state.iterations())));
  state.counters["GB/s"] = benchmark::Counter(
      bytes_per_iter * 1e-9 * static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}

// reference = -1, otherwise an Isa.
void bm_bilinear(benchmark::State& state, int isa) {
  kernels::reference::ResizeParams p;
  p.n = 1, p.in_h = 24, p.in_w = 78, p.channels = 128, p.out_h = 96, p.out_w = 312;
  auto x = filled(p.in_h * p.in_w * p.channels, 0.f);
  std::vector<float> y(p.out_h * p.out_w * p.channels);
  auto tables = kernels::cpu::make_bilinear_tables(p);
  for (auto _ : state) {
    if (isa < 0)
      kernels::reference::resize_bilinear(p, x.data(), y.data());
    else
      kernels::cpu::resize_bilinear(static_cast<Isa>(isa), p, tables, x.data(), y.data(),
                                    threads());
    benchmark::DoNotOptimize(y.data());
    benchmark::ClobberMemory();
  }
  report(state, 4.0 * static_cast<double>(x.size() + y.size()));
}

void bm_concat(benchmark::State& state, int isa) {
  const int64_t hw = 96 * 312, c = 128;
  std::vector<std::vector<float>> ins;
  for (int k = 0; k < 4; ++k) ins.push_back(filled(hw * c, static_cast<float>(k)));
  std::vector<float> y(hw * c * 4);
  const void* ptrs[4] = {ins[0].data(), ins[1].data(), ins[2].data(), ins[3].data()};
  const int64_t sizes[4] = {c, c, c, c};
  kernels::reference::ConcatParams p;
  p.outer = hw, p.inner = 1, p.num_inputs = 4;
  for (auto _ : state) {
    if (isa < 0)
      kernels::reference::concat(p, ptrs, sizes, y.data());
    else
      kernels::cpu::concat(p, ptrs, sizes, y.data(), threads());
    benchmark::DoNotOptimize(y.data());
    benchmark::ClobberMemory();
  }
  report(state, 4.0 * 2.0 * static_cast<double>(y.size()));
}

void bm_batch_norm_leaky(benchmark::State& state, int isa) {
  const int64_t rows = 96 * 312, C = 240;
  auto x = filled(rows * C, 0.f);
  std::vector<float> y(rows * C);
  auto g = filled(C, 1.f), b = filled(C, 0.f), m = filled(C, 0.f), v = filled(C, 2.f);
  kernels::reference::BatchNormParams p;
  p.rows = rows, p.channels = C, p.mode = BatchNormMode::InPlaceABN, p.epsilon = 1e-5f;
  p.act = Activation::LeakyRelu, p.leaky_slope = 0.01f;
  std::vector<float> scale(C), shift(C);
  kernels::reference::batch_norm_scale_shift(p, g.data(), b.data(), m.data(), v.data(),
                                             scale.data(), shift.data());
  for (auto _ : state) {
    if (isa < 0)
      kernels::reference::batch_norm(p, x.data(), g.data(), b.data(), m.data(), v.data(), y.data());
    else
      kernels::cpu::batch_norm(static_cast<Isa>(isa), x.data(), y.data(), rows, C, scale.data(),
                               shift.data(), p.act, p.leaky_slope, threads());
    benchmark::DoNotOptimize(y.data());
    benchmark::ClobberMemory();
  }
  report(state, 4.0 * 2.0 * static_cast<double>(x.size()));
}

void bm_sigmoid(benchmark::State& state, int isa) {
  const int64_t n = 96 * 312 * 240;
  auto x = filled(n, 0.f);
  std::vector<float> y(n);
  for (auto _ : state) {
    if (isa < 0)
      kernels::reference::sigmoid(x.data(), y.data(), n);
    else
      kernels::cpu::sigmoid(static_cast<Isa>(isa), x.data(), y.data(), n, threads());
    benchmark::DoNotOptimize(y.data());
    benchmark::ClobberMemory();
  }
  report(state, 4.0 * 2.0 * static_cast<double>(n));
}

void bm_memcpy(benchmark::State& state) {
  const size_t n = 96 * 312 * 240;
  auto x = filled(n, 0.f);
  std::vector<float> y(n);
  for (auto _ : state) {
    std::memcpy(y.data(), x.data(), n * sizeof(float));
    benchmark::DoNotOptimize(y.data());
    benchmark::ClobberMemory();
  }
  report(state, 4.0 * 2.0 * static_cast<double>(n));
}

const bool registered = [] {
  using Fn = void (*)(benchmark::State&, int);
  // Concat's fast kernel is one portable file (memcpy), so it has one "fast" row.
  const std::tuple<const char*, Fn, bool> cases[] = {
      {"resize/bilinear_128ch_24x78_to_96x312", bm_bilinear, true},
      {"concat/4x128ch_96x312", bm_concat, false},
      {"batch_norm_leaky/96x312x240", bm_batch_norm_leaky, true},
      {"sigmoid/96x312x240", bm_sigmoid, true},
  };
  auto add = [](const std::string& name, Fn fn, int isa) {
    benchmark::RegisterBenchmark(name.c_str(), fn, isa)
        ->Unit(benchmark::kMillisecond)
        ->UseRealTime();
  };
  for (const auto& [name, fn, per_isa] : cases) {
    add(std::string(name) + "/reference", fn, -1);
    if (!per_isa) {
      add(std::string(name) + "/fast", fn, static_cast<int>(kernels::default_isa()));
      continue;
    }
    for (Isa isa : kernels::supported_isas())
      add(std::string(name) + "/" + kernels::isa_name(isa), fn, static_cast<int>(isa));
  }
  benchmark::RegisterBenchmark("memcpy/28.8MB", bm_memcpy)
      ->Unit(benchmark::kMillisecond)
      ->UseRealTime();
  return true;
}();

}  // namespace

BENCHMARK_MAIN();
