// Fast depthwise Conv2d (groups == Cin == Cout, weights [C, KH, KW, 1]): a direct kernel vectorised
// over channels (NHWC). Each thread takes a band of output rows and walks it in vertical strips of
// output pixels, so the KH input row segments under a strip stay in L2 while the strip moves down
// (each input pixel is read from DRAM about once, not KH / stride times). Within a row segment,
// pixels outermost, then channel blocks (memory in order); the interior takes 4 pixels at a time
// without bounds checks, sharing each weight vector (from L1); the borders check each tap. Large
// outputs are written with non-temporal stores (no read-for-ownership of lines we overwrite whole).
// 3x3 and 5x5 are unrolled; other sizes use the generic loop. With vertical dilation d (stride 1),
// rows oy and oy + 1 share no input row but oy and oy + d share KH - 1, so the rows are walked
// oy = 0, d, 2d, ..., then 1, 1 + d, ...: the shared rows are still in L2. (Channel blocks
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
  const float* w = nullptr;  // packed [KH*KW][w_stride]
  int64_t w_stride = 0;
  const float* bias = nullptr;  // [C], never null (zeros when the op has none)
  const float* residual = nullptr;
  float* y = nullptr;
  bool stream = false;  // non-temporal stores where y's vectors are aligned (the caller fences)
  // Fetch the next output row's new input rows ahead (inputs larger than the caches).
  bool prefetch_rows = false;
  // The output row walked after oy is oy + row_step (dilation_h for dilated stride-1 layers,
  // below).
  int64_t row_step = 1;
};

// Output pixels [ox_begin, ox_end) of row (n, oy), for each ISA.
using DepthwiseRowFn = void (*)(const DepthwiseArgs&, int64_t n, int64_t oy, int64_t ox_begin,
                                int64_t ox_end);
MOPT_DECLARE_ISA_VARIANTS(void, depthwise_row,
                          (const DepthwiseArgs& a, int64_t n, int64_t oy, int64_t ox_begin,
                           int64_t ox_end));

class DepthwiseConv2d {
 public:
  DepthwiseConv2d(const reference::Conv2dParams& p, const float* w, const float* bias, Isa isa);
  void run(const reference::Conv2dParams& p, const float* x, const float* residual, float* y,
           int num_threads) const;

 private:
  std::vector<float> w_, bias_;
  int64_t w_stride_ = 0;
  DepthwiseRowFn row_ = nullptr;
};

}  // namespace mopt::kernels::cpu
