// Fast ArgMax over the last axis (int32, first maximum wins): rows in parallel. Portable.
#pragma once

#include <cstdint>

namespace mopt::kernels::cpu {

void arg_max(const float* x, int32_t* y, int64_t rows, int64_t cols, int num_threads);

}  // namespace mopt::kernels::cpu
