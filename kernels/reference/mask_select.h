// Reference MaskSelect: the mask logits of each detection's class (channel label + 1).
#pragma once

#include <cstdint>

namespace mopt::kernels::reference {

// logits [D, HW, K], classes [D] (0-based thing labels, label + 1 < K) -> out [D, HW].
void mask_select(const float* logits, const int32_t* classes, int64_t num_det, int64_t hw,
                 int channels, float* out);

}  // namespace mopt::kernels::reference
