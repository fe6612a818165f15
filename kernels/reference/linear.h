// Reference (oracle) Linear: y[n, m] = act(sum_k x[n, k] * w[m, k] + bias[m]).
#pragma once

#include <cstdint>

#include "kernels/op_params.h"

namespace mopt::kernels::reference {

struct LinearParams {
  int64_t n = 1, k = 1, m = 1;  // x [n, k], w [m, k], y [n, m]
  Activation act = Activation::None;
  float leaky_slope = 0.01f;
};

void linear(const LinearParams& p, const float* x, const float* w, const float* bias, float* y);

}  // namespace mopt::kernels::reference
