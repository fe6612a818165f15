// The body of one RoIAlign output row, included once per ISA translation unit
// (multi_level_roi_align.cc, multi_level_roi_align_avx2.cc, multi_level_roi_align_avx512.cc) inside
// an anonymous namespace, so nothing compiled with AVX flags is shared with baseline code.
#pragma once

#include <cstdint>

#include "kernels/reference/multi_level_roi_align.h"

namespace {

inline void roi_align_row_impl(const mopt::kernels::reference::RoIFeatureLevel& f, int C,
                               const mopt::kernels::reference::RoIGeometry& g, int ph, int OW,
                               float* out) {
  using mopt::kernels::reference::axis_sample;
  using mopt::kernels::reference::AxisSample;
  const float count = g.count;
  for (int pw = 0; pw < OW; ++pw) {
    float* __restrict acc = out + static_cast<int64_t>(pw) * C;
    for (int c = 0; c < C; ++c) acc[c] = 0.f;
    for (int iy = 0; iy < g.grid_h; ++iy) {
      const float y = g.start_y + ph * g.bin_h +
                      static_cast<float>(iy + .5f) * g.bin_h / static_cast<float>(g.grid_h);
      const AxisSample sy = axis_sample(y, f.height);
      if (!sy.valid) continue;
      const float* row_lo = f.data + static_cast<int64_t>(sy.low) * f.width * C;
      const float* row_hi = f.data + static_cast<int64_t>(sy.high) * f.width * C;
      for (int ix = 0; ix < g.grid_w; ++ix) {
        const float x = g.start_x + pw * g.bin_w +
                        static_cast<float>(ix + .5f) * g.bin_w / static_cast<float>(g.grid_w);
        const AxisSample sx = axis_sample(x, f.width);
        if (!sx.valid) continue;
        const float w1 = sy.h * sx.h, w2 = sy.h * sx.l, w3 = sy.l * sx.h, w4 = sy.l * sx.l;
        const float* __restrict v1 = row_lo + static_cast<int64_t>(sx.low) * C;
        const float* __restrict v2 = row_lo + static_cast<int64_t>(sx.high) * C;
        const float* __restrict v3 = row_hi + static_cast<int64_t>(sx.low) * C;
        const float* __restrict v4 = row_hi + static_cast<int64_t>(sx.high) * C;
        for (int c = 0; c < C; ++c) acc[c] += w1 * v1[c] + w2 * v2[c] + w3 * v3[c] + w4 * v4[c];
      }
    }
    for (int c = 0; c < C; ++c) acc[c] /= count;
  }
}

}  // namespace

// The entry points, once for every ISA (kernels/isa.h, MOPT_DECLARE_ISA_VARIANTS).
#ifdef MOPT_ISA_SUFFIX
namespace mopt::kernels::cpu {
void MOPT_ISA_SUFFIX(roi_align_row)(const reference::RoIFeatureLevel& f, int channels,
                                    const reference::RoIGeometry& g, int ph, int out_w,
                                    float* out) {
  roi_align_row_impl(f, channels, g, ph, out_w, out);
}
}  // namespace mopt::kernels::cpu
#endif
