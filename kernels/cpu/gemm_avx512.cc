// AVX-512 GEMM micro-kernels: 12 x 32, 8 x 48 or 6 x 64 (24 zmm accumulators); narrower last
// panels; two rows share a vector for the last 8 of 8, 24 and 40 columns (interleaved lanes).
#include <algorithm>
#include <cmath>
#include <cstring>

#include "kernels/cpu/gemm.h"
#include "kernels/cpu/gemm_ukernel.h"
#include "kernels/cpu/vec_avx512.h"

namespace {

using mopt::kernels::cpu::Epilogue;

// n = 16 NV + 8 columns (24, 40: the 24- and 40-channel projection convs; 8: packed_pairs_tile),
// GemmKernel::paired. Columns 0 .. 16 NV - 1 as usual, one accumulator per row and vector; the last
// 8 columns of two rows share one vector, row 0 in the even lanes and row 1 in the odd lanes, so
// every FMA lane is a real output where a row of 40 columns would fill 2.5 vectors. The panel
// holds, per k, the 16 NV columns and then the last 8 each twice; the pair's A operand is the two
// rows' broadcasts blended.
constexpr int kPrefetchTiles = 2;  // how far ahead A is fetched (1 and 4: slower, packed pairs)

// 8 floats of row 0 in the low half, 8 of row 1 (if any) in the high half. row1 - 8 stays inside
// the rows: ldc >= 8.
inline __m512 load_halves(const float* row0, const float* row1) {
  const __m512 lo = _mm512_maskz_loadu_ps(0x00FF, row0);
  return row1 ? _mm512_mask_loadu_ps(lo, 0xFF00, row1 - 8) : lo;
}

inline void store_halves(float* row0, float* row1, __m512 v) {
  _mm512_mask_storeu_ps(row0, 0x00FF, v);
  if (row1) _mm512_mask_storeu_ps(row1 - 8, 0xFF00, v);
}

inline __m512 epilogue_act(__m512 x, const Epilogue& epi) {
  if (epi.act == mopt::Activation::Relu) return _mm512_max_ps(x, _mm512_setzero_ps());
  if (epi.act == mopt::Activation::LeakyRelu)
    return _mm512_fmadd_ps(_mm512_set1_ps(epi.slope), _mm512_min_ps(x, _mm512_setzero_ps()),
                           _mm512_max_ps(x, _mm512_setzero_ps()));
  return x;
}

// A shared vector (even lanes row 0, odd lanes row 1) through the epilogue into 8 columns of each
// row (row1 null: one row). bias8 and res0 / res1 (residual rows) may be null.
inline void finish_shared(__m512 acc, float* row0, float* row1, const float* bias8,
                          const float* res0, const float* res1, bool first, const Epilogue* epi) {
  // Even lanes (row 0) to the low half, odd lanes (row 1) to the high half.
  const __m512i deinterleave =
      _mm512_set_epi32(15, 13, 11, 9, 7, 5, 3, 1, 14, 12, 10, 8, 6, 4, 2, 0);
  __m512 x = _mm512_maskz_permutexvar_ps(0xFFFF, deinterleave,
                                         acc);  // maskz: GCC 12 warns on the plain form
  if (!first) x = _mm512_add_ps(x, load_halves(row0, row1));
  if (epi) {
    if (bias8) x = _mm512_add_ps(x, _mm512_broadcast_f32x8(_mm256_loadu_ps(bias8)));
    x = epilogue_act(x, *epi);
    if (res0) x = _mm512_add_ps(x, load_halves(res0, res1));
  }
  store_halves(row0, row1, x);
}

// R rows (even; the last one absent when `odd`), NV full vectors per row plus the shared tail.
template <int NV, int R>
void paired_tile(bool odd, int64_t kc, const float* a, int64_t lda, const float* b, float* c,
                 int64_t ldc, bool first, const Epilogue* epi) {
  constexpr int P = R / 2, LDB = 16 * NV + 16;
  __m512 acc[R][NV], tail[P];
#pragma GCC unroll 16
  for (int r = 0; r < R; ++r)
    for (int v = 0; v < NV; ++v) acc[r][v] = _mm512_setzero_ps();
#pragma GCC unroll 16
  for (int p = 0; p < P; ++p) tail[p] = _mm512_setzero_ps();
  // The last row of an odd tile reads row 0 again (its lanes are not stored).
  const int64_t last_row = odd ? (R - 2) * lda : (R - 1) * lda;
  // Rows follow each other in A (1x1 convs, Linear): fetch the tile after next, one cache line per
  // k, while this one computes.
  const float* ahead = a + int64_t(kPrefetchTiles * R) * lda;
  const int64_t lines = int64_t(R) * ((kc + 15) / 16);
  const float* bk = b;
  for (int64_t k = 0; k < kc; ++k, bk += LDB) {
    if (k < lines)
      _mm_prefetch(reinterpret_cast<const char*>(ahead + (k % R) * lda + (k / R) * 16),
                   _MM_HINT_T0);
    __m512 bv[NV];
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v) bv[v] = _mm512_loadu_ps(bk + 16 * v);
    const __m512 bt = _mm512_loadu_ps(bk + 16 * NV);
#pragma GCC unroll 16
    for (int p = 0; p < P; ++p) {
      const __m512 a0 = _mm512_set1_ps(a[(2 * p) * lda + k]);
      const __m512 a1 = _mm512_set1_ps(a[(p == P - 1 ? last_row : (2 * p + 1) * lda) + k]);
#pragma GCC unroll 4
      for (int v = 0; v < NV; ++v) {
        acc[2 * p][v] = _mm512_fmadd_ps(a0, bv[v], acc[2 * p][v]);
        acc[2 * p + 1][v] = _mm512_fmadd_ps(a1, bv[v], acc[2 * p + 1][v]);
      }
      tail[p] = _mm512_fmadd_ps(_mm512_mask_blend_ps(0xAAAA, a0, a1), bt, tail[p]);
    }
  }
  const bool sigmoid = epi && epi->act == mopt::Activation::Sigmoid;
  const bool add_residual = epi && epi->residual && !sigmoid;  // sigmoid adds it below
  const bool nt = epi && epi->stream && !sigmoid;
  const int rows = odd ? R - 1 : R;
#pragma GCC unroll 16
  for (int r = 0; r < R; ++r) {
    if (r >= rows) break;
    float* cr = c + r * ldc;
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v) {
      __m512 x = acc[r][v];
      if (!first) x = _mm512_add_ps(x, _mm512_loadu_ps(cr + 16 * v));
      if (epi) {
        if (epi->bias) x = _mm512_add_ps(x, _mm512_loadu_ps(epi->bias + 16 * v));
        x = epilogue_act(x, *epi);
        if (add_residual)
          x = _mm512_add_ps(x, _mm512_loadu_ps(epi->residual + r * epi->ldr + 16 * v));
      }
      if (nt && reinterpret_cast<uintptr_t>(cr + 16 * v) % 64 == 0)
        _mm512_stream_ps(cr + 16 * v, x);
      else
        _mm512_storeu_ps(cr + 16 * v, x);
    }
  }
  constexpr int T0 = 16 * NV;  // first column of the tail
#pragma GCC unroll 16
  for (int p = 0; p < P; ++p) {
    float* row0 = c + (2 * p) * ldc + T0;
    float* row1 = odd && p == P - 1 ? nullptr : row0 + ldc;
    const float* res0 = add_residual ? epi->residual + (2 * p) * epi->ldr + T0 : nullptr;
    const float* res1 = add_residual && row1 ? res0 + epi->ldr : nullptr;
    finish_shared(tail[p], row0, row1, epi && epi->bias ? epi->bias + T0 : nullptr, res0, res1,
                  first, epi);
  }
  if (sigmoid) {
    for (int r = 0; r < rows; ++r) {
      float* cr = c + r * ldc;
      for (int j = 0; j < T0 + 8; ++j) {
        const float s = 1.f / (1.f + std::exp(-cr[j]));
        cr[j] = epi->residual ? s + epi->residual[r * epi->ldr + j] : s;
      }
    }
  }
}

constexpr int kPairChunk = 128;  // k per packing round (the packed pairs stay in L1)

inline void pack_pair(const float* x, const float* y, int64_t kk, float* dst) {
  const __m512i lo = _mm512_set_epi32(23, 7, 22, 6, 21, 5, 20, 4, 19, 3, 18, 2, 17, 1, 16, 0);
  const __m512i hi = _mm512_set_epi32(31, 15, 30, 14, 29, 13, 28, 12, 27, 11, 26, 10, 25, 9, 24, 8);
  for (int64_t j = 0; j < kk; j += 16) {
    const __mmask16 m = kk - j >= 16 ? __mmask16(0xFFFF) : V16::mask(static_cast<int>(kk - j));
    const __m512 vx = _mm512_maskz_loadu_ps(m, x + j);
    const __m512 vy = y ? _mm512_maskz_loadu_ps(m, y + j) : _mm512_setzero_ps();
    _mm512_storeu_ps(dst + 2 * j, _mm512_permutex2var_ps(vx, lo, vy));
    _mm512_storeu_ps(dst + 2 * j + 16, _mm512_permutex2var_ps(vx, hi, vy));
  }
}

// 8 columns: with no full vectors the blended broadcasts above cost more than the FMAs, so the
// pairs' A is packed as (a0[k], a1[k]) and read with one 64-bit broadcast per k. P pairs (2P rows,
// the last one absent when `odd`), V = 1 vector per pair.
template <int V, int P>
void packed_pairs_tile(bool odd, int64_t kc, const float* a, int64_t lda, const float* b, float* c,
                       int64_t ldc, bool first, const Epilogue* epi) {
  __m512 acc[P][V];
#pragma GCC unroll 16
  for (int p = 0; p < P; ++p)
    for (int v = 0; v < V; ++v) acc[p][v] = _mm512_setzero_ps();
  alignas(64) float packed[P][2 * kPairChunk];
  for (int64_t k0 = 0; k0 < kc; k0 += kPairChunk) {
    const int64_t kk = std::min<int64_t>(kPairChunk, kc - k0);
    for (int p = 0; p < P; ++p) {
      const float* x = a + (2 * p) * lda + k0;
      const float* y = odd && p == P - 1 ? nullptr : x + lda;
      pack_pair(x, y, kk, packed[p]);
    }
    const float* bk = b + k0 * 16 * V;
    // Rows follow each other in A (1x1 convs, Linear): fetch this chunk of the tile after next,
    // one cache line per k, while this one computes (the packing reads the chunk in one burst).
    const float* ahead = a + int64_t(kPrefetchTiles * 2 * P) * lda + k0;
    const int64_t lines = int64_t(2 * P) * ((kk + 15) / 16);
    for (int64_t k = 0; k < kk; ++k, bk += 16 * V) {
      if (k < lines)
        _mm_prefetch(
            reinterpret_cast<const char*>(ahead + (k % (2 * P)) * lda + (k / (2 * P)) * 16),
            _MM_HINT_T0);
      __m512 bv[V];
      for (int v = 0; v < V; ++v) bv[v] = _mm512_loadu_ps(bk + 16 * v);
      for (int p = 0; p < P; ++p) {
        double both;
        std::memcpy(&both, &packed[p][2 * k], sizeof both);
        const __m512 a01 = _mm512_castpd_ps(_mm512_set1_pd(both));
        for (int v = 0; v < V; ++v) acc[p][v] = _mm512_fmadd_ps(a01, bv[v], acc[p][v]);
      }
    }
  }
  const bool sigmoid = epi && epi->act == mopt::Activation::Sigmoid;
  const bool add_residual = epi && epi->residual && !sigmoid;  // sigmoid adds it below
#pragma GCC unroll 16
  for (int p = 0; p < P; ++p) {
    float* row0 = c + (2 * p) * ldc;
    float* row1 = odd && p == P - 1 ? nullptr : row0 + ldc;
    const float* res0 = add_residual ? epi->residual + (2 * p) * epi->ldr : nullptr;
    const float* res1 = add_residual && row1 ? res0 + epi->ldr : nullptr;
    for (int v = 0; v < V; ++v)
      finish_shared(acc[p][v], row0 + 8 * v, row1 ? row1 + 8 * v : nullptr,
                    epi && epi->bias ? epi->bias + 8 * v : nullptr, res0 ? res0 + 8 * v : nullptr,
                    res1 ? res1 + 8 * v : nullptr, first, epi);
  }
  if (sigmoid) {
    for (int r = 0; r < 2 * P - (odd ? 1 : 0); ++r) {
      float* cr = c + r * ldc;
      for (int j = 0; j < 8 * V; ++j) {
        const float s = 1.f / (1.f + std::exp(-cr[j]));
        cr[j] = epi->residual ? s + epi->residual[r * epi->ldr + j] : s;
      }
    }
  }
}

using TileFn = void (*)(bool odd, int64_t kc, const float* a, int64_t lda, const float* b, float* c,
                        int64_t ldc, bool first, const Epilogue* epi);

// A full tile of `Rows` rows, or (row tails) two rows at a time: two instantiations per width,
// because every row count would be unrolled in full, which a sanitizer build turns into minutes of
// compile time.
template <TileFn Full, TileFn Two, int Rows>
void tile_or_row_pairs(int mr, int64_t kc, const float* a, int64_t lda, const float* b, float* c,
                       int64_t ldc, bool first, const Epilogue* epi) {
  if (mr == Rows) {
    Full(false, kc, a, lda, b, c, ldc, first, epi);
    return;
  }
  for (int r = 0; r < mr; r += 2) {
    Epilogue rows_epi;
    if (epi) {
      rows_epi = *epi;
      if (epi->residual) rows_epi.residual = epi->residual + r * epi->ldr;
    }
    Two(r + 1 == mr, kc, a + r * lda, lda, b, c + r * ldc, ldc, first, epi ? &rows_epi : nullptr);
  }
}

// Rows per tile for 24 and 40 columns: 24 and 25 accumulators; 12 pairs for 8 columns.
constexpr int kPairs8 = 12, kRows24 = 16, kRows40 = 10;

void ukernel_paired_avx512(int mr, int nr, int64_t kc, const float* a, int64_t lda, const float* b,
                           float* c, int64_t ldc, bool first, const Epilogue* epi) {
  switch (nr) {
    case 8:
      tile_or_row_pairs<packed_pairs_tile<1, kPairs8>, packed_pairs_tile<1, 1>, 2 * kPairs8>(
          mr, kc, a, lda, b, c, ldc, first, epi);
      break;
    case 24:
      tile_or_row_pairs<paired_tile<1, kRows24>, paired_tile<1, 2>, kRows24>(mr, kc, a, lda, b, c,
                                                                             ldc, first, epi);
      break;
    default:
      tile_or_row_pairs<paired_tile<2, kRows40>, paired_tile<2, 2>, kRows40>(mr, kc, a, lda, b, c,
                                                                             ldc, first, epi);
      break;
  }
}

void ukernel_avx512(int mr, int nr, int64_t kc, const float* a, int64_t lda, const float* b,
                    float* c, int64_t ldc, bool first, const mopt::kernels::cpu::Epilogue* epi) {
  // The panel holds ceil(nr / 16) vectors per k.
  switch ((nr + 15) / 16) {
    case 1:
      ukernel_rows<V16, 1>(mr, kc, a, lda, b, 16, c, ldc, nr, first, epi);
      break;
    case 2:
      ukernel_rows<V16, 2>(mr, kc, a, lda, b, 32, c, ldc, nr, first, epi);
      break;
    case 3:
      ukernel_rows<V16, 3>(mr, kc, a, lda, b, 48, c, ldc, nr, first, epi);
      break;
    default:
      ukernel_rows<V16, 4>(mr, kc, a, lda, b, 64, c, ldc, nr, first, epi);
      break;
  }
}

}  // namespace

namespace mopt::kernels::cpu {

// 8, 24 and 40 columns (e.g. the 40- and 24-channel projection convs) take row pairs. Otherwise
// every shape keeps 24 zmm accumulators: 12 x 32, 8 x 48 or 6 x 64. A layer that fits one panel
// takes the narrowest that covers it (so A is read once, e.g. 40 columns = one 48-wide panel);
// wider layers take 32 unless 48 divides them exactly (240 = 5 x 48).
GemmKernel gemm_kernel_avx512(int64_t n) {
  if (n == 8) return {2 * kPairs8, 8, 16, ukernel_paired_avx512, true};
  if (n == 24) return {kRows24, 24, 16, ukernel_paired_avx512, true};
  if (n == 40) return {kRows40, 40, 16, ukernel_paired_avx512, true};
  if (n <= 32) return {12, 32, 16, ukernel_avx512};
  if (n <= 48) return {8, 48, 16, ukernel_avx512};
  if (n <= 64) return {6, 64, 16, ukernel_avx512};
  if (n % 32 != 0 && n % 48 == 0) return {8, 48, 16, ukernel_avx512};
  return {12, 32, 16, ukernel_avx512};
}

}  // namespace mopt::kernels::cpu
