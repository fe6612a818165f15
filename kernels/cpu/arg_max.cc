#include "kernels/cpu/arg_max.h"

#include "mopt/thread_pool.h"

namespace mopt::kernels::cpu {

void arg_max(const float* x, int32_t* y, int64_t rows, int64_t cols, int num_threads) {
  parallel_for(rows, num_threads, [&](int64_t r) {
    const float* in = x + r * cols;
    float best = in[0];
    int32_t index = 0;
    for (int64_t c = 1; c < cols; ++c)
      if (in[c] > best) best = in[c], index = static_cast<int32_t>(c);
    y[r] = index;
  });
}

}  // namespace mopt::kernels::cpu
