#include "kernels/cpu/max_pool2d.h"

#include <algorithm>
#include <limits>

#include "mopt/thread_pool.h"

namespace mopt::kernels::cpu {

void max_pool2d(const reference::MaxPool2dParams& p, const float* x, float* y, int num_threads) {
  const int64_t C = p.channels, rows = p.n * p.out_h;
  parallel_for(rows, num_threads, [&](int64_t r) {
    const int64_t n = r / p.out_h, oy = r % p.out_h;
    const int64_t y_begin = std::max<int64_t>(0, oy * p.stride_h - p.pad_top);
    const int64_t y_end = std::min<int64_t>(p.in_h, oy * p.stride_h - p.pad_top + p.kernel_h);
    for (int64_t ox = 0; ox < p.out_w; ++ox) {
      const int64_t x_begin = std::max<int64_t>(0, ox * p.stride_w - p.pad_left);
      const int64_t x_end = std::min<int64_t>(p.in_w, ox * p.stride_w - p.pad_left + p.kernel_w);
      float* out = y + (r * p.out_w + ox) * C;
      for (int64_t c = 0; c < C; ++c) out[c] = -std::numeric_limits<float>::infinity();
      for (int64_t iy = y_begin; iy < y_end; ++iy)
        for (int64_t ix = x_begin; ix < x_end; ++ix) {
          const float* in = x + ((n * p.in_h + iy) * p.in_w + ix) * C;
          for (int64_t c = 0; c < C; ++c) out[c] = in[c] > out[c] ? in[c] : out[c];
        }
    }
  });
}

}  // namespace mopt::kernels::cpu
