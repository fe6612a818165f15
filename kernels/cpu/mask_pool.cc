#include "kernels/cpu/mask_pool.h"

#include <algorithm>

#include "kernels/reference/box_coding.h"
#include "mopt/thread_pool.h"

namespace mopt::kernels::cpu {

void mask_pool(const float* mask, const float* features, int64_t num_det, int height, int width,
               int channels, float epsilon, float* out, int num_threads) {
  const int MW = 2 * width;
  parallel_for(num_det, num_threads, [&](int64_t d) {
    const float* m = mask + d * (4 * height * width);
    const float* f = features + d * height * width * channels;
    float* __restrict o = out + d * channels;
    for (int c = 0; c < channels; ++c) o[c] = 0.f;
    float wsum = 0.f;
    for (int y = 0; y < height; ++y) {
      const float* r0 = m + (2 * y) * MW;
      const float* r1 = r0 + MW;
      for (int x = 0; x < width; ++x) {
        const float z =
            std::max(std::max(r0[2 * x], r0[2 * x + 1]), std::max(r1[2 * x], r1[2 * x + 1]));
        const float w = reference::sigmoid(z);
        wsum += w;
        const float* __restrict fv = f + (y * width + x) * channels;
        for (int c = 0; c < channels; ++c) o[c] += w * fv[c];
      }
    }
    const float denom = wsum + epsilon;
    for (int c = 0; c < channels; ++c) o[c] /= denom;
  });
}

}  // namespace mopt::kernels::cpu
