// Fast Conv2d (NHWC, OHWI weights): implicit GEMM over taps with the packed-B micro-kernels of
// gemm.h, for dense and grouped convs of any kernel size, stride, dilation and padding. Depthwise
// convs (groups == Cin == Cout) go to depthwise_conv2d.h instead.
#pragma once

#include <cstddef>
#include <vector>

#include "kernels/cpu/gemm.h"
#include "kernels/reference/conv2d.h"

namespace mopt::kernels::cpu {

class Conv2dGemm {
 public:
  // p: the maximum shapes; w: OHWI weights. Packs the weights once.
  Conv2dGemm(const reference::Conv2dParams& p, const float* w, Isa isa);
  size_t scratch_bytes() const;
  // p.n may be smaller than at construction (a variable batch); scratch holds scratch_bytes().
  void run(const reference::Conv2dParams& p, const float* x, const float* bias,
           const float* residual, float* y, int num_threads, float* scratch) const;

 private:
  reference::Conv2dParams p_;
  GemmKernel g_;
  std::vector<PackedB> packed_;  // one per group
  int max_threads_ = 1;
};

}  // namespace mopt::kernels::cpu
