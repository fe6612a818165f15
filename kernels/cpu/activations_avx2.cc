// AVX2+FMA sigmoid and exp. exp: Cephes' expf (range reduction by ln 2 in two parts, degree-5
// polynomial), max relative error 1.2e-7 on [-87, 88] (measured vs double exp); inputs are clamped
// to [-88.37, 88.37].
#include <immintrin.h>

#include <cmath>

#include "kernels/cpu/activations.h"

namespace mopt::kernels::cpu::detail {

namespace {

inline __m256 exp256(__m256 x) {
  const __m256 hi = _mm256_set1_ps(88.3762626647949f), lo = _mm256_set1_ps(-88.3762626647949f);
  x = _mm256_min_ps(_mm256_max_ps(x, lo), hi);
  __m256 fx = _mm256_fmadd_ps(x, _mm256_set1_ps(1.44269504088896341f), _mm256_set1_ps(0.5f));
  fx = _mm256_floor_ps(fx);
  x = _mm256_fnmadd_ps(fx, _mm256_set1_ps(0.693359375f), x);
  x = _mm256_fnmadd_ps(fx, _mm256_set1_ps(-2.12194440e-4f), x);
  __m256 z = _mm256_mul_ps(x, x);
  __m256 y = _mm256_set1_ps(1.9875691500e-4f);
  y = _mm256_fmadd_ps(y, x, _mm256_set1_ps(1.3981999507e-3f));
  y = _mm256_fmadd_ps(y, x, _mm256_set1_ps(8.3334519073e-3f));
  y = _mm256_fmadd_ps(y, x, _mm256_set1_ps(4.1665795894e-2f));
  y = _mm256_fmadd_ps(y, x, _mm256_set1_ps(1.6666665459e-1f));
  y = _mm256_fmadd_ps(y, x, _mm256_set1_ps(5.0000001201e-1f));
  y = _mm256_fmadd_ps(y, z, _mm256_add_ps(x, _mm256_set1_ps(1.f)));
  // 2^fx through the exponent bits; fx + 127 >= 0 after the clamp.
  __m256i e =
      _mm256_slli_epi32(_mm256_add_epi32(_mm256_cvttps_epi32(fx), _mm256_set1_epi32(127)), 23);
  return _mm256_mul_ps(y, _mm256_castsi256_ps(e));
}

inline __m256 sigmoid256(__m256 x) {
  const __m256 one = _mm256_set1_ps(1.f);
  __m256 e = exp256(_mm256_sub_ps(_mm256_setzero_ps(), x));
  return _mm256_div_ps(one, _mm256_add_ps(one, e));
}

// The tail goes through a zero-padded register so results do not depend on the position.
template <typename F>
inline void apply(const float* x, float* y, int64_t count, F f) {
  int64_t i = 0;
  for (; i + 8 <= count; i += 8) _mm256_storeu_ps(y + i, f(_mm256_loadu_ps(x + i)));
  if (i < count) {
    alignas(32) float buf[8] = {};
    for (int64_t k = i; k < count; ++k) buf[k - i] = x[k];
    _mm256_store_ps(buf, f(_mm256_load_ps(buf)));
    for (int64_t k = i; k < count; ++k) y[k] = buf[k - i];
  }
}

}  // namespace

void sigmoid_avx2(const float* x, float* y, int64_t count) { apply(x, y, count, sigmoid256); }
void exp_avx2(const float* x, float* y, int64_t count) { apply(x, y, count, exp256); }

}  // namespace mopt::kernels::cpu::detail
