// Fast Slice: the innermost dimensions that are kept whole are one contiguous run, copied with
// memcpy; runs in parallel. Portable.
#pragma once

#include "kernels/reference/slice.h"

namespace mopt::kernels::cpu {

// p.in_shape holds the actual input shape.
void slice(const reference::SliceParams& p, const void* x, void* y, int num_threads);

}  // namespace mopt::kernels::cpu
