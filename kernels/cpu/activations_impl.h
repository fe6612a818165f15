// The vector exp and sigmoid, written once over the vector traits V (vec_avx2.h, vec_avx512.h);
// the generated per-ISA units define the entry points. exp: Cephes' expf (range reduction by ln 2
// in two parts, degree-5 polynomial), max relative error 1.2e-7 on [-87, 88] (measured against
// double exp); inputs are clamped to [-88.37, 88.37].
#pragma once

#include <cstdint>

#include "kernels/cpu/activations.h"

namespace {

template <class V>
inline typename V::T exp_v(typename V::T x) {
  using T = typename V::T;
  x = V::min(V::max(x, V::set1(-88.3762626647949f)), V::set1(88.3762626647949f));
  const T fx = V::floor(V::fma(x, V::set1(1.44269504088896341f), V::set1(0.5f)));
  x = V::fnma(fx, V::set1(0.693359375f), x);
  x = V::fnma(fx, V::set1(-2.12194440e-4f), x);
  const T z = V::mul(x, x);
  T y = V::set1(1.9875691500e-4f);
  y = V::fma(y, x, V::set1(1.3981999507e-3f));
  y = V::fma(y, x, V::set1(8.3334519073e-3f));
  y = V::fma(y, x, V::set1(4.1665795894e-2f));
  y = V::fma(y, x, V::set1(1.6666665459e-1f));
  y = V::fma(y, x, V::set1(5.0000001201e-1f));
  y = V::fma(y, z, V::add(x, V::set1(1.f)));
  return V::mul(y, V::pow2i(fx));  // fx + 127 >= 0 after the clamp
}

template <class V>
inline typename V::T sigmoid_v(typename V::T x) {
  const typename V::T one = V::set1(1.f);
  return V::div(one, V::add(one, exp_v<V>(V::sub(V::zero(), x))));
}

// The tail is loaded zero-filled, so a lane's result does not depend on its position.
template <class V, typename F>
inline void apply_v(const float* x, float* y, int64_t count, F f) {
  int64_t i = 0;
  for (; i + V::kWidth <= count; i += V::kWidth) V::store(y + i, f(V::load(x + i)));
  if (i < count) {
    const int n = static_cast<int>(count - i);
    V::store_partial(y + i, f(V::load_partial(x + i, n)), n);
  }
}

}  // namespace

#ifdef MOPT_VEC
namespace mopt::kernels::cpu::detail {
void MOPT_ISA_SUFFIX(sigmoid)(const float* x, float* y, int64_t count) {
  apply_v<MOPT_VEC>(x, y, count, sigmoid_v<MOPT_VEC>);
}
void MOPT_ISA_SUFFIX(exp)(const float* x, float* y, int64_t count) {
  apply_v<MOPT_VEC>(x, y, count, exp_v<MOPT_VEC>);
}
}  // namespace mopt::kernels::cpu::detail
#endif
