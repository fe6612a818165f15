#include "kernels/cpu/softmax.h"

#include <cmath>

#include "mopt/thread_pool.h"

namespace mopt::kernels::cpu {

void softmax(const float* x, float* y, int64_t rows, int64_t cols, int num_threads) {
  parallel_for(rows, num_threads, [&](int64_t r) {
    const float* in = x + r * cols;
    float* out = y + r * cols;
    float m = in[0];
    for (int64_t c = 1; c < cols; ++c) m = in[c] > m ? in[c] : m;
    float sum = 0.f;
    for (int64_t c = 0; c < cols; ++c) {
      out[c] = std::exp(in[c] - m);
      sum += out[c];
    }
    const float inv = 1.f / sum;
    for (int64_t c = 0; c < cols; ++c) out[c] *= inv;
  });
}

}  // namespace mopt::kernels::cpu
