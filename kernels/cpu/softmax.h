// Fast Softmax over the last axis: rows in parallel, float arithmetic with std::exp. Portable;
// softmax runs on class scores (small rows), so it is not a bottleneck.
#pragma once

#include <cstdint>

namespace mopt::kernels::cpu {

void softmax(const float* x, float* y, int64_t rows, int64_t cols, int num_threads);

}  // namespace mopt::kernels::cpu
