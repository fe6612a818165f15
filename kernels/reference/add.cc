#include "kernels/reference/add.h"

#include "kernels/reference/activations.h"

namespace mopt::kernels::reference {

void add(const float* a, const float* b, float* y, int64_t count, Activation act,
         float leaky_slope) {
  for (int64_t i = 0; i < count; ++i) y[i] = activate(a[i] + b[i], act, leaky_slope);
}

}  // namespace mopt::kernels::reference
