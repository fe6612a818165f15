#include "kernels/reference/arg_max.h"

namespace mopt::kernels::reference {

void arg_max(const float* x, int32_t* y, int64_t rows, int64_t cols) {
  for (int64_t r = 0; r < rows; ++r) {
    const float* in = x + r * cols;
    int64_t best = 0;
    for (int64_t c = 1; c < cols; ++c)
      if (in[c] > in[best]) best = c;  // strict: the first maximum wins
    y[r] = static_cast<int32_t>(best);
  }
}

}  // namespace mopt::kernels::reference
