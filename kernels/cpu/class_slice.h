// Fast ClassSlice: one contiguous copy per detection.
#pragma once

#include <cstdint>

namespace mopt::kernels::cpu {

void class_slice(const float* x, const int32_t* classes, int64_t num_det, int slice_size,
                 int num_thing, float* out, int num_threads);

}  // namespace mopt::kernels::cpu
