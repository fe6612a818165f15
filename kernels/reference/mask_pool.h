// Reference MaskPool (the tracking head's mask pooling):
// w = maxpool2x2/2(sigmoid(mask logits)); pooled[c] = sum(w * f[c]) / (sum(w) + eps).
#pragma once

#include <cstdint>

namespace mopt::kernels::reference {

// mask [D, 2H, 2W] logits, features [D, H, W, C] -> out [D, C].
void mask_pool(const float* mask, const float* features, int64_t num_det, int height, int width,
               int channels, float epsilon, float* out);

}  // namespace mopt::kernels::reference
