// Reference (oracle) ConvTranspose2d: NHWC input, weights [cout, kh, kw, cin], plain loops.
#pragma once

#include <cstdint>

#include "kernels/op_params.h"

namespace mopt::kernels::reference {

struct ConvTranspose2dParams {
  int64_t n = 1, h = 1, w = 1, cin = 1;  // input [n, h, w, cin]
  int64_t oh = 1, ow = 1, cout = 1;      // output [n, oh, ow, cout] (after cropping)
  int kh = 2, kw = 2, stride_h = 2, stride_w = 2;
  int pad_top = 0, pad_left = 0;  // cropped from the top/left of the full output
  Activation act = Activation::None;
  float leaky_slope = 0.01f;
};

// y[n, iy*s + ky - pad_top, ix*s + kx - pad_left, co] += x[n,iy,ix,ci] * w[co,ky,kx,ci]; then bias,
// act.
void conv_transpose2d(const ConvTranspose2dParams& p, const float* x, const float* w,
                      const float* bias, float* y);

}  // namespace mopt::kernels::reference
