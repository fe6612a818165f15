// Range projection's point loop compiled for AVX2 (see range_projection_impl.h).
#include "kernels/cpu/range_projection.h"
#include "kernels/cpu/range_projection_impl.h"

namespace mopt::kernels::cpu::detail {

void project_points_avx2(const float* points, int64_t begin, int64_t end, int64_t stride,
                         const RangeProjectionParams& p, int32_t* pixel_of_point,
                         float* point_range) {
  project_points_impl(points, begin, end, stride, p, pixel_of_point, point_range);
}

}  // namespace mopt::kernels::cpu::detail
