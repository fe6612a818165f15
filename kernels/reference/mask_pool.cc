#include "kernels/reference/mask_pool.h"

#include <algorithm>

#include "kernels/reference/box_coding.h"

namespace mopt::kernels::reference {

void mask_pool(const float* mask, const float* features, int64_t num_det, int height, int width,
               int channels, float epsilon, float* out) {
  const int MW = 2 * width;
  for (int64_t d = 0; d < num_det; ++d) {
    const float* m = mask + d * (4 * height * width);
    const float* f = features + d * height * width * channels;
    float* o = out + d * channels;
    for (int c = 0; c < channels; ++c) o[c] = 0.f;
    float wsum = 0.f;
    for (int y = 0; y < height; ++y) {
      for (int x = 0; x < width; ++x) {
        float w = 0.f;
        for (int dy = 0; dy < 2; ++dy)
          for (int dx = 0; dx < 2; ++dx)
            w = std::max(w, sigmoid(m[(2 * y + dy) * MW + 2 * x + dx]));
        wsum += w;
        for (int c = 0; c < channels; ++c) o[c] += w * f[(y * width + x) * channels + c];
      }
    }
    for (int c = 0; c < channels; ++c) o[c] /= wsum + epsilon;
  }
}

}  // namespace mopt::kernels::reference
