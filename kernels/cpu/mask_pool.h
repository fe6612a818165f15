// Fast MaskPool: detections in parallel; per cell one sigmoid of the 2x2 max logit (sigmoid is
// monotone), then a vectorised channel accumulation.
#pragma once

#include <cstdint>

namespace mopt::kernels::cpu {

void mask_pool(const float* mask, const float* features, int64_t num_det, int height, int width,
               int channels, float epsilon, float* out, int num_threads);

}  // namespace mopt::kernels::cpu
