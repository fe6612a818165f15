#include "kernels/reference/max_pool2d.h"

#include <limits>

namespace mopt::kernels::reference {

void max_pool2d(const MaxPool2dParams& p, const float* x, float* y) {
  for (int64_t n = 0; n < p.n; ++n)
    for (int64_t oy = 0; oy < p.out_h; ++oy)
      for (int64_t ox = 0; ox < p.out_w; ++ox)
        for (int64_t c = 0; c < p.channels; ++c) {
          float best = -std::numeric_limits<float>::infinity();
          for (int ky = 0; ky < p.kernel_h; ++ky)
            for (int kx = 0; kx < p.kernel_w; ++kx) {
              int64_t iy = oy * p.stride_h - p.pad_top + ky;
              int64_t ix = ox * p.stride_w - p.pad_left + kx;
              if (iy < 0 || iy >= p.in_h || ix < 0 || ix >= p.in_w) continue;
              float v = x[((n * p.in_h + iy) * p.in_w + ix) * p.channels + c];
              if (v > best) best = v;
            }
          y[((n * p.out_h + oy) * p.out_w + ox) * p.channels + c] = best;
        }
}

}  // namespace mopt::kernels::reference
