#include "kernels/reference/mask_select.h"

namespace mopt::kernels::reference {

void mask_select(const float* logits, const int32_t* classes, int64_t num_det, int64_t hw,
                 int channels, float* out) {
  for (int64_t d = 0; d < num_det; ++d)
    for (int64_t p = 0; p < hw; ++p)
      out[d * hw + p] = logits[(d * hw + p) * channels + classes[d] + 1];
}

}  // namespace mopt::kernels::reference
