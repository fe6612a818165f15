// Fast MaskSelect: a strided gather of channel label + 1, detections in parallel.
#pragma once

#include <cstdint>

namespace mopt::kernels::cpu {

void mask_select(const float* logits, const int32_t* classes, int64_t num_det, int64_t hw,
                 int channels, float* out, int num_threads);

}  // namespace mopt::kernels::cpu
