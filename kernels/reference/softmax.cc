#include "kernels/reference/softmax.h"

#include <cmath>

namespace mopt::kernels::reference {

void softmax(const float* x, float* y, int64_t rows, int64_t cols) {
  for (int64_t r = 0; r < rows; ++r) {
    const float* in = x + r * cols;
    float* out = y + r * cols;
    float m = in[0];
    for (int64_t c = 1; c < cols; ++c) m = in[c] > m ? in[c] : m;
    double sum = 0;
    for (int64_t c = 0; c < cols; ++c) sum += std::exp(static_cast<double>(in[c] - m));
    for (int64_t c = 0; c < cols; ++c)
      out[c] = static_cast<float>(std::exp(static_cast<double>(in[c] - m)) / sum);
  }
}

}  // namespace mopt::kernels::reference
