#include "kernels/cpu/activations.h"

#include <algorithm>
#include <cmath>

#include "mopt/thread_pool.h"

namespace mopt::kernels::cpu {

namespace detail {

void sigmoid_scalar(const float* x, float* y, int64_t count) {
  for (int64_t i = 0; i < count; ++i) y[i] = 1.f / (1.f + std::exp(-x[i]));
}

void exp_scalar(const float* x, float* y, int64_t count) {
  for (int64_t i = 0; i < count; ++i) y[i] = std::exp(x[i]);
}

}  // namespace detail

namespace {

// Chunks of 16K floats: big enough to amortise the OpenMP overhead, small enough to balance.
constexpr int64_t kChunk = 16384;

constexpr auto kSigmoid = MOPT_ISA_VARIANTS(detail::sigmoid);
constexpr auto kExp = MOPT_ISA_VARIANTS(detail::exp);

void sigmoid_chunk(Isa isa, const float* x, float* y, int64_t count) {
  kSigmoid.at(isa)(x, y, count);
}

}  // namespace

void relu(const float* x, float* y, int64_t count, int num_threads) {
  parallel_chunks(count, num_threads, kChunk, [&](int64_t b, int64_t e, int) {
    for (int64_t i = b; i < e; ++i) y[i] = x[i] > 0.f ? x[i] : 0.f;
  });
}

void leaky_relu(const float* x, float* y, int64_t count, float slope, int num_threads) {
  parallel_chunks(count, num_threads, kChunk, [&](int64_t b, int64_t e, int) {
    // max(v, 0) + slope * min(v, 0) is exactly v >= 0 ? v : slope * v, and GCC vectorises it (with
    // -ftrapping-math it will not if-convert the conditional multiply).
    for (int64_t i = b; i < e; ++i) y[i] = std::max(x[i], 0.f) + slope * std::min(x[i], 0.f);
  });
}

void sigmoid(Isa isa, const float* x, float* y, int64_t count, int num_threads) {
  parallel_chunks(count, num_threads, kChunk,
                  [&](int64_t b, int64_t e, int) { sigmoid_chunk(isa, x + b, y + b, e - b); });
}

void activate_inplace(Isa isa, float* y, int64_t count, Activation act, float slope) {
  switch (act) {
    case Activation::None:
      return;
    case Activation::Relu:
      for (int64_t i = 0; i < count; ++i) y[i] = y[i] > 0.f ? y[i] : 0.f;
      return;
    case Activation::LeakyRelu:
      for (int64_t i = 0; i < count; ++i) y[i] = std::max(y[i], 0.f) + slope * std::min(y[i], 0.f);
      return;
    case Activation::Sigmoid:
      sigmoid_chunk(isa, y, y, count);
      return;
  }
}

void exp_f32(Isa isa, const float* x, float* y, int64_t count) { kExp.at(isa)(x, y, count); }

}  // namespace mopt::kernels::cpu
