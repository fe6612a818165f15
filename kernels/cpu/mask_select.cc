#include "kernels/cpu/mask_select.h"

#include "mopt/thread_pool.h"

namespace mopt::kernels::cpu {

void mask_select(const float* logits, const int32_t* classes, int64_t num_det, int64_t hw,
                 int channels, float* out, int num_threads) {
  parallel_for(num_det, num_threads, [&](int64_t d) {
    const float* src = logits + d * hw * channels + classes[d] + 1;
    float* dst = out + d * hw;
    for (int64_t p = 0; p < hw; ++p) dst[p] = src[p * channels];
  });
}

}  // namespace mopt::kernels::cpu
