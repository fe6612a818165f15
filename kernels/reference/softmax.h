// Reference Softmax over the last axis, numerically stable (the row maximum is subtracted).
#pragma once

#include <cstdint>

namespace mopt::kernels::reference {

void softmax(const float* x, float* y, int64_t rows, int64_t cols);

}  // namespace mopt::kernels::reference
