#include "kernels/reference/batch_norm.h"

#include <cmath>
#include <vector>

#include "kernels/reference/activations.h"

namespace mopt::kernels::reference {

void batch_norm_scale_shift(const BatchNormParams& p, const float* gamma, const float* beta,
                            const float* mean, const float* var, float* scale, float* shift) {
  for (int64_t c = 0; c < p.channels; ++c) {
    float g = p.mode == BatchNormMode::InPlaceABN ? std::fabs(gamma[c]) + p.epsilon : gamma[c];
    scale[c] = g / std::sqrt(var[c] + p.epsilon);
    shift[c] = beta[c] - mean[c] * scale[c];
  }
}

void batch_norm(const BatchNormParams& p, const float* x, const float* gamma, const float* beta,
                const float* mean, const float* var, float* y) {
  std::vector<float> scale(p.channels), shift(p.channels);
  batch_norm_scale_shift(p, gamma, beta, mean, var, scale.data(), shift.data());
  for (int64_t r = 0; r < p.rows; ++r)
    for (int64_t c = 0; c < p.channels; ++c) {
      int64_t i = r * p.channels + c;
      y[i] = activate(x[i] * scale[c] + shift[c], p.act, p.leaky_slope);
    }
}

}  // namespace mopt::kernels::reference
