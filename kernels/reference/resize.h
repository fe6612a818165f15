// Reference ResizeNearest / ResizeBilinear (align_corners = False) over H and W of an NHWC tensor,
// with the index and weight rules of PyTorch's CPU kernels (float32 arithmetic).
#pragma once

#include <cstdint>

namespace mopt::kernels::reference {

struct ResizeParams {
  int64_t n = 0, in_h = 0, in_w = 0, channels = 0;
  int64_t out_h = 0, out_w = 0;
};

// PyTorch's nearest_idx: scale = (float)in / (float)out, src = min((int)floorf(dst * scale), in -
// 1).
int64_t nearest_source_index(int64_t dst, int64_t in_size, int64_t out_size);

// One output coordinate of a bilinear resize: y = l0 * x[i0] + l1 * x[i1].
struct BilinearTap {
  int64_t i0 = 0, i1 = 0;
  float l0 = 1.f, l1 = 0.f;
};
// PyTorch's area_pixel_compute_source_index + compute_indices_weights_linear, align_corners =
// False.
BilinearTap bilinear_tap(int64_t dst, int64_t in_size, int64_t out_size);

void resize_nearest(const ResizeParams& p, const float* x, float* y);
void resize_bilinear(const ResizeParams& p, const float* x, float* y);

}  // namespace mopt::kernels::reference
