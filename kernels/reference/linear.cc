#include "kernels/reference/linear.h"

#include "kernels/reference/conv2d.h"

namespace mopt::kernels::reference {

void linear(const LinearParams& p, const float* x, const float* w, const float* bias, float* y) {
  for (int64_t n = 0; n < p.n; ++n)
    for (int64_t m = 0; m < p.m; ++m) {
      double acc = bias ? bias[m] : 0.0;
      for (int64_t k = 0; k < p.k; ++k) acc += double(x[n * p.k + k]) * double(w[m * p.k + k]);
      y[n * p.m + m] = activate(static_cast<float>(acc), p.act, p.leaky_slope);
    }
}

}  // namespace mopt::kernels::reference
