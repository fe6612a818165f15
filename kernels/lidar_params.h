// Parameters of the LiDAR host kernels (range projection and kNN back-projection), shared by the
// reference and the fast implementations. Neutral: no graph IR types.
#pragma once

#include <cstdint>

#include "mopt/postops.h"

namespace mopt::kernels {

// Spherical projection of a scan into an H x W range image: column from the azimuth, row from the
// elevation between fov_down and fov_up; the closest point wins a pixel.
struct RangeProjectionParams {
  int height = 64;
  int width = 2048;
  double fov_up_rad = 0.0;
  double fov_down_rad = 0.0;
  const float* mean = nullptr;  // 5 channels: range, x, y, z, remission
  const float* std = nullptr;
};

// What a projection produces besides the network input.
struct RangeProjectionOutput {
  int32_t* pixel_of_point = nullptr;  // n: row * W + col, or -1 (a point at the origin)
  float* point_range = nullptr;       // n: |xyz|
  int32_t* point_of_pixel = nullptr;  // H * W: index of the winning (closest) point, or -1
  float* range_image = nullptr;       // H * W: range of the winning point, 0 where empty
  // Normalised [range, x, y, z, remission] per pixel (0 where empty), rows of `image_row_floats`
  // floats (>= W * 5; the tail of each row and rows >= H up to `image_rows` are zeroed). May be
  // null.
  float* image = nullptr;
  int64_t image_row_floats = 0;
  int image_rows = 0;
};

// RangeNet++'s kNN over the range image (k nearest of a window x window neighbourhood in range
// difference weighted by 1 - Gaussian(sigma); neighbours farther than cutoff metres do not vote):
// the public post-op struct, one for both sides.
using ::mopt::KnnParams;

}  // namespace mopt::kernels
