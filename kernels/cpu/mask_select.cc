#include "kernels/cpu/mask_select.h"

namespace mopt::kernels::cpu {

void mask_select(const float* logits, const int32_t* classes, int64_t num_det, int64_t hw,
                 int channels, float* out, int num_threads) {
#pragma omp parallel for schedule(static) num_threads(num_threads)
  for (int64_t d = 0; d < num_det; ++d) {
    const float* src = logits + d * hw * channels + classes[d] + 1;
    float* dst = out + d * hw;
    for (int64_t p = 0; p < hw; ++p) dst[p] = src[p * channels];
  }
}

}  // namespace mopt::kernels::cpu
