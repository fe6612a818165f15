// Reference (oracle) Conv2d: NHWC input, OHWI weights, plain loops, single-threaded.
#pragma once

#include <cstdint>

#include "kernels/op_params.h"
#include "kernels/reference/activations.h"  // activate(): the fused activation, before the residual

namespace mopt::kernels::reference {

struct Conv2dParams {
  int64_t n = 1, h = 1, w = 1, cin = 1;  // input [n, h, w, cin]
  int64_t oh = 1, ow = 1, cout = 1;      // output [n, oh, ow, cout]
  int kh = 1, kw = 1;                    // weight [cout, kh, kw, cin / groups]
  int stride_h = 1, stride_w = 1, dilation_h = 1, dilation_w = 1;
  int pad_top = 0, pad_left = 0;  // bottom/right padding only shape oh/ow
  int groups = 1;
  Activation act = Activation::None;
  float leaky_slope = 0.01f;
};

// y = act(conv(x, w) + bias) + residual; bias and residual may be null.
void conv2d(const Conv2dParams& p, const float* x, const float* w, const float* bias,
            const float* residual, float* y);

}  // namespace mopt::kernels::reference
