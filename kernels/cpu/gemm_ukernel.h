// The micro-kernel template, instantiated in gemm_avx2.cc and gemm_avx512.cc with a TU-local vector
// type V:
//   V::kWidth, V::T, V::load, V::store, V::store_partial(p, v, count), V::set1, V::zero, V::fma,
//   V::add, V::max, V::min, V::mul.
// The instantiations are TU-local because V is.
#pragma once

#include <cmath>
#include <cstdint>

#include "kernels/cpu/gemm.h"

template <class V, int MR, int NV>
inline void ukernel_tile(int64_t kc, const float* a, int64_t lda, const float* b, int64_t ldb,
                         float* c, int64_t ldc, int nr, bool first,
                         const mopt::kernels::cpu::Epilogue* epi) {
  using T = typename V::T;
  constexpr int W = V::kWidth;
  T acc[MR][NV];
#pragma GCC unroll 16
  for (int r = 0; r < MR; ++r)
    for (int v = 0; v < NV; ++v) acc[r][v] = V::zero();
  for (int64_t k = 0; k < kc; ++k) {
    T bv[NV];
    for (int v = 0; v < NV; ++v) bv[v] = V::load(b + k * ldb + v * W);
    for (int r = 0; r < MR; ++r) {
      T av = V::set1(a[r * lda + k]);
      for (int v = 0; v < NV; ++v) acc[r][v] = V::fma(av, bv[v], acc[r][v]);
    }
  }
  const bool full = nr == NV * W;
  const bool sigmoid = epi && epi->act == mopt::Activation::Sigmoid;
  const bool nt = epi && epi->stream && !sigmoid;  // sigmoid re-reads C below
  // Fully unrolled so the accumulators stay in registers (no round trip through the stack).
#pragma GCC unroll 16
  for (int r = 0; r < MR; ++r) {
    float* cr = c + r * ldc;
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v) {
      const int cols = nr - v * W;
      if (cols <= 0) break;
      T x = acc[r][v];
      if (!first) x = V::add(x, V::load_partial(cr + v * W, cols));
      if (epi) {
        if (epi->bias) x = V::add(x, V::load_partial(epi->bias + v * W, cols));
        if (epi->act == mopt::Activation::Relu) {
          x = V::max(x, V::zero());
        } else if (epi->act == mopt::Activation::LeakyRelu) {
          // x >= 0 ? x : slope * x == max(x, 0) + slope * min(x, 0)
          x = V::fma(V::set1(epi->slope), V::min(x, V::zero()), V::max(x, V::zero()));
        }
        if (epi->residual && !sigmoid)
          x = V::add(x, V::load_partial(epi->residual + r * epi->ldr + v * W, cols));
      }
      if (nt && cols >= W && reinterpret_cast<uintptr_t>(cr + v * W) % (W * sizeof(float)) == 0)
        V::stream(cr + v * W, x);
      else if (full || cols >= W)
        V::store(cr + v * W, x);
      else
        V::store_partial(cr + v * W, x, cols);
    }
  }
  if (sigmoid) {
    // Rare (no conv in the network uses it): a scalar pass after the stores keeps the SIMD path
    // free of exp (a call there would force the accumulators through the stack).
    for (int r = 0; r < MR; ++r) {
      float* cr = c + r * ldc;
      for (int j = 0; j < nr; ++j) {
        float s = 1.f / (1.f + std::exp(-cr[j]));
        cr[j] = epi->residual ? s + epi->residual[r * epi->ldr + j] : s;
      }
    }
  }
}

template <class V, int NV>
inline void ukernel_rows(int mr, int64_t kc, const float* a, int64_t lda, const float* b,
                         int64_t ldb, float* c, int64_t ldc, int nr, bool first,
                         const mopt::kernels::cpu::Epilogue* epi) {
  switch (mr) {
#define MOPT_UK_CASE(n)                                                 \
  case n:                                                               \
    ukernel_tile<V, n, NV>(kc, a, lda, b, ldb, c, ldc, nr, first, epi); \
    break;
    MOPT_UK_CASE(1)
    MOPT_UK_CASE(2)
    MOPT_UK_CASE(3)
    MOPT_UK_CASE(4)
    MOPT_UK_CASE(5)
    MOPT_UK_CASE(6)
    MOPT_UK_CASE(7)
    MOPT_UK_CASE(8)
    MOPT_UK_CASE(9)
    MOPT_UK_CASE(10)
    MOPT_UK_CASE(11)
    MOPT_UK_CASE(12)
#undef MOPT_UK_CASE
    default:
      break;
  }
}
