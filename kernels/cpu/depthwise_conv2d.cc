#include "kernels/cpu/depthwise_conv2d.h"

#include <immintrin.h>

#include <algorithm>
#include <cstdint>

#include "kernels/cpu/gemm.h"
#include "mopt/thread_pool.h"

namespace mopt::kernels::cpu {

namespace {
constexpr int64_t kStripBytes = 256 << 10;
}  // namespace

void depthwise_row_scalar(const DepthwiseArgs& a, int64_t n, int64_t oy, int64_t ox_begin,
                          int64_t ox_end) {
  const auto& p = a.p;
  const int64_t C = p.cin;
  float* yrow = a.y + (n * p.oh + oy) * p.ow * C;
  for (int64_t ox = ox_begin; ox < ox_end; ++ox) {
    float* yp = yrow + ox * C;
    std::copy(a.bias, a.bias + C, yp);
    for (int ky = 0; ky < p.kh; ++ky) {
      const int64_t iy = oy * p.stride_h + int64_t(ky) * p.dilation_h - p.pad_top;
      if (iy < 0 || iy >= p.h) continue;
      for (int kx = 0; kx < p.kw; ++kx) {
        const int64_t ix = ox * p.stride_w + int64_t(kx) * p.dilation_w - p.pad_left;
        if (ix < 0 || ix >= p.w) continue;
        const float* xp = a.x + ((n * p.h + iy) * p.w + ix) * C;
        const float* wp = a.w + (ky * p.kw + kx) * a.w_stride;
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
  // Rows of 256k channels are padded by a cache line: unpadded, the taps of a channel block lie
  // 1 KB apart and share 4 of the 64 L1 sets with the input pixels.
  w_stride_ = C % 256 == 0 ? C + 16 : C;
  w_.assign(static_cast<size_t>(taps * w_stride_), 0.f);
  for (int64_t c = 0; c < C; ++c)
    for (int64_t t = 0; t < taps; ++t) w_[t * w_stride_ + c] = w[c * taps + t];
  bias_.assign(static_cast<size_t>(C), 0.f);
  if (bias) std::copy(bias, bias + C, bias_.begin());
  // The SIMD rows keep at most 16 input row pointers on the stack.
  if (p.kh > 16) isa = Isa::Scalar;
  row_ = MOPT_ISA_VARIANTS(depthwise_row).at(isa);
}

void DepthwiseConv2d::run(const reference::Conv2dParams& p, const float* x, const float* residual,
                          float* y, int num_threads) const {
  if (p.n <= 0) return;
  DepthwiseArgs a;
  a.p = p;
  a.x = x;
  a.w = w_.data();
  a.w_stride = w_stride_;
  a.bias = bias_.data();
  a.residual = residual;
  a.y = y;
  // Outputs larger than the caches go straight to memory (64-byte aligned y, as the runtime's
  // arena gives); smaller ones stay cached for the next layer.
  const size_t out_bytes = size_t(p.n * p.oh * p.ow * p.cout) * sizeof(float);
  a.stream = out_bytes >= kStreamBytes && reinterpret_cast<uintptr_t>(y) % 64 == 0;
  a.prefetch_rows = size_t(p.n * p.h * p.w * p.cin) * sizeof(float) >= kStreamBytes;
  // Strip width: the KH input row segments under a strip take about kStripBytes (L2).
  const int64_t seg_px_bytes = int64_t(p.kh) * p.stride_w * p.cin * int64_t(sizeof(float));
  int64_t strip = std::max<int64_t>(8, kStripBytes / std::max<int64_t>(seg_px_bytes, 1) / 4 * 4);
  if (strip >= p.ow) strip = p.ow;
  const int64_t rows = p.n * p.oh;
  const int64_t d = p.stride_h == 1 && p.dilation_h > 1 && p.oh > p.dilation_h ? p.dilation_h : 1;
  a.row_step = d;
  // Row j of an image in walking order: phases (oy mod d) one after the other; the first
  // oh mod d phases have one row more.
  const int64_t base = p.oh / d, extra = p.oh % d, long_rows = extra * (base + 1);
  auto output_row = [&](int64_t j) {
    if (j < long_rows) return j / (base + 1) + j % (base + 1) * d;
    j -= long_rows;
    return extra + j / base + j % base * d;
  };
  const int threads = static_cast<int>(std::max<int64_t>(1, std::min<int64_t>(num_threads, rows)));
  // Contiguous bands of rows (in walking order), each walked strip by strip.
  parallel_chunks(rows, threads, 0, [&](int64_t r0, int64_t r1, int) {
    for (int64_t ox0 = 0; ox0 < p.ow; ox0 += strip) {
      const int64_t ox1 = std::min(p.ow, ox0 + strip);
      for (int64_t r = r0; r < r1; ++r) row_(a, r / p.oh, output_row(r % p.oh), ox0, ox1);
    }
    if (a.stream) _mm_sfence();  // make the non-temporal stores visible before the join
  });
}

}  // namespace mopt::kernels::cpu
