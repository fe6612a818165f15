#include "kernels/cpu/depthwise_conv2d.h"

#include <algorithm>

namespace mopt::kernels::cpu {

void depthwise_row_scalar(const DepthwiseArgs& a, int64_t n, int64_t oy) {
  const auto& p = a.p;
  const int64_t C = p.cin;
  float* yrow = a.y + (n * p.oh + oy) * p.ow * C;
  for (int64_t ox = 0; ox < p.ow; ++ox) {
    float* yp = yrow + ox * C;
    std::copy(a.bias, a.bias + C, yp);
    for (int ky = 0; ky < p.kh; ++ky) {
      const int64_t iy = oy * p.stride_h + int64_t(ky) * p.dilation_h - p.pad_top;
      if (iy < 0 || iy >= p.h) continue;
      for (int kx = 0; kx < p.kw; ++kx) {
        const int64_t ix = ox * p.stride_w + int64_t(kx) * p.dilation_w - p.pad_left;
        if (ix < 0 || ix >= p.w) continue;
        const float* xp = a.x + ((n * p.h + iy) * p.w + ix) * C;
        const float* wp = a.w + (ky * p.kw + kx) * C;
        for (int64_t c = 0; c < C; ++c) yp[c] += xp[c] * wp[c];  // vectorised over channels
      }
    }
    const float* rp = a.residual ? a.residual + ((n * p.oh + oy) * p.ow + ox) * C : nullptr;
    for (int64_t c = 0; c < C; ++c) {
      float v = reference::activate(yp[c], p.act, p.leaky_slope);
      yp[c] = rp ? v + rp[c] : v;
    }
  }
}

DepthwiseConv2d::DepthwiseConv2d(const reference::Conv2dParams& p, const float* w,
                                 const float* bias, Isa isa) {
  const int64_t C = p.cout, taps = int64_t(p.kh) * p.kw;
  w_.assign(static_cast<size_t>(taps * C), 0.f);
  for (int64_t c = 0; c < C; ++c)
    for (int64_t t = 0; t < taps; ++t) w_[t * C + c] = w[c * taps + t];
  bias_.assign(static_cast<size_t>(C), 0.f);
  if (bias) std::copy(bias, bias + C, bias_.begin());
  // The SIMD rows keep at most 16 input row pointers on the stack.
  if (p.kh > 16) isa = Isa::Scalar;
  row_ = isa == Isa::Avx512 ? depthwise_row_avx512
         : isa == Isa::Avx2 ? depthwise_row_avx2
                            : depthwise_row_scalar;
}

void DepthwiseConv2d::run(const reference::Conv2dParams& p, const float* x, const float* residual,
                          float* y, int num_threads) const {
  if (p.n <= 0) return;
  DepthwiseArgs a;
  a.p = p;
  a.x = x;
  a.w = w_.data();
  a.bias = bias_.data();
  a.residual = residual;
  a.y = y;
  const int64_t rows = p.n * p.oh;
#pragma omp parallel for schedule(static) num_threads(num_threads)
  for (int64_t r = 0; r < rows; ++r) row_(a, r / p.oh, r % p.oh);
}

}  // namespace mopt::kernels::cpu
