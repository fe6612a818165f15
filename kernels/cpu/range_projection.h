// Fast range projection: the pixel of every point in parallel, then one pass that keeps the
// closest point per pixel (the later index on equal range), the same assignment as the
// reference's stable sort, without sorting. Portable.
#pragma once

#include <cstdint>

#include "kernels/lidar_params.h"

namespace mopt::kernels::cpu {

void range_projection(const float* points, int64_t n, int64_t stride,
                      const RangeProjectionParams& p, const RangeProjectionOutput& out,
                      int num_threads);

}  // namespace mopt::kernels::cpu
