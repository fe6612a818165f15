// Reference MaxPool2d over H and W of an NHWC tensor. Padding is -inf (it never wins).
#pragma once

#include <cstdint>

namespace mopt::kernels::reference {

struct MaxPool2dParams {
  int64_t n = 0, in_h = 0, in_w = 0, channels = 0;
  int64_t out_h = 0, out_w = 0;
  int kernel_h = 2, kernel_w = 2, stride_h = 2, stride_w = 2;
  int pad_top = 0, pad_left = 0;
};

void max_pool2d(const MaxPool2dParams& p, const float* x, float* y);

}  // namespace mopt::kernels::reference
