// Fast Concat: one memcpy per (outer index, input), parallel over the outer index. Portable
// (memory-bound).
#pragma once

#include <cstdint>

#include "kernels/reference/concat.h"

namespace mopt::kernels::cpu {

void concat(const reference::ConcatParams& p, const void* const* inputs, const int64_t* axis_sizes,
            void* y, int num_threads);

}  // namespace mopt::kernels::cpu
