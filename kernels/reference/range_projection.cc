#include "kernels/reference/range_projection.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <vector>

namespace mopt::kernels::reference {

int32_t project_point(float x, float y, float z, const RangeProjectionParams& p, float* range) {
  // Double precision: the exporter's training data (numpy float64) must land on the same pixels.
  const double dx = x, dy = y, dz = z;
  const double r = std::sqrt(dx * dx + dy * dy + dz * dz);
  *range = static_cast<float>(r);
  if (!(r > 0)) return -1;
  const double yaw = -std::atan2(dy, dx);
  const double pitch = std::asin(std::clamp(dz / r, -1.0, 1.0));
  const double fov = p.fov_up_rad - p.fov_down_rad;
  const double u = 0.5 * (yaw / M_PI + 1.0) * p.width;
  const double v = (1.0 - (pitch - p.fov_down_rad) / fov) * p.height;
  const int col = static_cast<int>(std::clamp(std::floor(u), 0.0, p.width - 1.0));
  const int row = static_cast<int>(std::clamp(std::floor(v), 0.0, p.height - 1.0));
  return row * p.width + col;
}

void range_projection(const float* points, int64_t n, int64_t stride,
                      const RangeProjectionParams& p, const RangeProjectionOutput& out) {
  const int64_t pixels = static_cast<int64_t>(p.height) * p.width;
  for (int64_t i = 0; i < n; ++i) {
    const float* q = points + i * stride;
    out.pixel_of_point[i] = project_point(q[0], q[1], q[2], p, &out.point_range[i]);
  }
  std::fill(out.point_of_pixel, out.point_of_pixel + pixels, -1);
  std::fill(out.range_image, out.range_image + pixels, 0.0f);
  std::vector<int64_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(),
                   [&](int64_t a, int64_t b) { return out.point_range[a] > out.point_range[b]; });
  for (int64_t i : order) {
    const int32_t px = out.pixel_of_point[i];
    if (px < 0) continue;
    out.point_of_pixel[px] = static_cast<int32_t>(i);
    out.range_image[px] = out.point_range[i];
  }
  if (!out.image) return;
  std::fill(out.image, out.image + out.image_row_floats * out.image_rows, 0.0f);
  for (int row = 0; row < p.height; ++row)
    for (int col = 0; col < p.width; ++col) {
      const int32_t i = out.point_of_pixel[row * p.width + col];
      if (i < 0) continue;
      const float* q = points + i * stride;
      const float v[5] = {out.point_range[i], q[0], q[1], q[2], q[3]};
      float* dst = out.image + row * out.image_row_floats + col * 5;
      for (int c = 0; c < 5; ++c) dst[c] = (v[c] - p.mean[c]) / p.std[c];
    }
}

}  // namespace mopt::kernels::reference
