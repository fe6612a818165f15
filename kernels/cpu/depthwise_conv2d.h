// Fast depthwise Conv2d (groups == Cin == Cout, weights [C, KH, KW, 1]): a direct kernel vectorised
// over channels (NHWC). Per output row, pixels outermost, then channel blocks (memory in order); the
// interior takes 4 pixels at a time without bounds checks, sharing each weight vector (from L1); the
// borders check each tap. 3x3 and 5x5 are unrolled; other sizes use the generic loop. (Channel blocks
// outermost with the weights in registers measured 1.5-2x slower here: strided DRAM access.)
#pragma once

#include <cstdint>
#include <vector>

#include "kernels/isa.h"
#include "kernels/reference/conv2d.h"

namespace mopt::kernels::cpu {

struct DepthwiseArgs {
  reference::Conv2dParams p;
  const float* x = nullptr;
  const float* w = nullptr;     // packed [KH*KW][C]
  const float* bias = nullptr;  // [C], never null (zeros when the op has none)
  const float* residual = nullptr;
  float* y = nullptr;
};

// One output row (n, oy) for each ISA.
void depthwise_row_scalar(const DepthwiseArgs& a, int64_t n, int64_t oy);
void depthwise_row_avx2(const DepthwiseArgs& a, int64_t n, int64_t oy);
void depthwise_row_avx512(const DepthwiseArgs& a, int64_t n, int64_t oy);

class DepthwiseConv2d {
 public:
  DepthwiseConv2d(const reference::Conv2dParams& p, const float* w, const float* bias, Isa isa);
  void run(const reference::Conv2dParams& p, const float* x, const float* residual, float* y,
           int num_threads) const;

 private:
  std::vector<float> w_, bias_;
  void (*row_)(const DepthwiseArgs&, int64_t, int64_t) = nullptr;
};

}  // namespace mopt::kernels::cpu
