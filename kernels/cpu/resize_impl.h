// One output row of the bilinear resize, included by resize{,_avx2,_avx512}.cc (internal linkage).
#pragma once

#include "kernels/cpu/resize.h"

namespace mopt::kernels::cpu {
namespace {

inline void bilinear_row_impl(const ResizeParams& p, const BilinearTables& t, const float* x,
                              float* y, int64_t n, int64_t oy) {
  const int64_t C = p.channels;
  const float* r0 = x + (n * p.in_h + t.y0[oy]) * p.in_w * C;
  const float* r1 = x + (n * p.in_h + t.y1[oy]) * p.in_w * C;
  const float h0 = t.ly0[oy], h1 = t.ly1[oy];
  float* out = y + (n * p.out_h + oy) * p.out_w * C;
  for (int64_t ox = 0; ox < p.out_w; ++ox) {
    const float* a = r0 + t.x0[ox] * C;
    const float* b = r0 + t.x1[ox] * C;
    const float* c = r1 + t.x0[ox] * C;
    const float* d = r1 + t.x1[ox] * C;
    const float w0 = t.lx0[ox], w1 = t.lx1[ox];
    float* o = out + ox * C;
    // The reference's (and PyTorch's) order of operations.
    for (int64_t k = 0; k < C; ++k)
      o[k] = h0 * (w0 * a[k] + w1 * b[k]) + h1 * (w0 * c[k] + w1 * d[k]);
  }
}

}  // namespace
}  // namespace mopt::kernels::cpu

// The entry points, once for every ISA (kernels/isa.h, MOPT_DECLARE_ISA_VARIANTS).
#ifdef MOPT_ISA_SUFFIX
namespace mopt::kernels::cpu::detail {
void MOPT_ISA_SUFFIX(bilinear_row)(const ResizeParams& p, const BilinearTables& t, const float* x,
                                   float* y, int64_t n, int64_t oy) {
  bilinear_row_impl(p, t, x, y, n, oy);
}
}  // namespace mopt::kernels::cpu::detail
#endif
