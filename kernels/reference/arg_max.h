// Reference ArgMax over the last axis: int32 index of the first maximum of each row.
#pragma once

#include <cstdint>

namespace mopt::kernels::reference {

void arg_max(const float* x, int32_t* y, int64_t rows, int64_t cols);

}  // namespace mopt::kernels::reference
