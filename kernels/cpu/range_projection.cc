#include "kernels/cpu/range_projection.h"

#include <algorithm>

#define MOPT_ISA_SUFFIX(name) name##_scalar
#include "kernels/cpu/range_projection_impl.h"
#undef MOPT_ISA_SUFFIX
#include "mopt/thread_pool.h"

namespace mopt::kernels::cpu {

void range_projection(Isa isa, const float* points, int64_t n, int64_t stride,
                      const RangeProjectionParams& p, const RangeProjectionOutput& out,
                      int num_threads) {
  const int64_t pixels = static_cast<int64_t>(p.height) * p.width;
  const detail::ProjectPointsFn project = MOPT_ISA_VARIANTS(detail::project_points).at(isa);
  constexpr int64_t kChunk = 4096;
  parallel_chunks(n, num_threads, kChunk, [&](int64_t begin, int64_t end, int) {
    project(points, begin, end, stride, p, out.pixel_of_point, out.point_range);
  });
  std::fill(out.point_of_pixel, out.point_of_pixel + pixels, -1);
  std::fill(out.range_image, out.range_image + pixels, 0.0f);
  for (int64_t i = 0; i < n; ++i) {
    const int32_t px = out.pixel_of_point[i];
    if (px < 0) continue;
    // Ascending i: "<=" lets the later of two equal ranges win, as the stable sort does.
    const int32_t cur = out.point_of_pixel[px];
    if (cur < 0 || out.point_range[i] <= out.point_range[cur]) {
      out.point_of_pixel[px] = static_cast<int32_t>(i);
      out.range_image[px] = out.point_range[i];
    }
  }
  if (!out.image) return;
  parallel_for(out.image_rows, num_threads, [&](int64_t row_index) {
    const int row = static_cast<int>(row_index);
    float* dst_row = out.image + row * out.image_row_floats;
    std::fill(dst_row, dst_row + out.image_row_floats, 0.0f);
    if (row >= p.height) return;
    const int32_t* owner = out.point_of_pixel + static_cast<int64_t>(row) * p.width;
    for (int col = 0; col < p.width; ++col) {
      const int32_t i = owner[col];
      if (i < 0) continue;
      const float* q = points + i * stride;
      const float v[5] = {out.point_range[i], q[0], q[1], q[2], q[3]};
      float* dst = dst_row + col * 5;
      for (int c = 0; c < 5; ++c) dst[c] = (v[c] - p.mean[c]) / p.std[c];
    }
  });
}

}  // namespace mopt::kernels::cpu
