// Stride-1, undilated, ungrouped 3x3 Conv2d by Winograd F(4x4, 3x3) (Lavin & Gray, 2016): every
// 4x4 output tile is A^T [U ⊙ (B^T d B)] A over its 6x6 input patch d, with U = G g G^T the
// transformed weights (computed once, in double, at load). The 36 element-wise products of a block
// of tiles are 36 GEMMs [tiles x Cin] x [Cin x Cout] on the packed-B micro-kernels of gemm.h, so a
// tile costs 36 instead of 144 multiply-adds per (Cin, Cout) pair. The result differs from the
// direct sum by rounding only, but more of it (tests/test_op_conv2d.cc states the bound).
#pragma once

#include <cstddef>
#include <vector>

#include "kernels/cpu/gemm.h"
#include "kernels/reference/conv2d.h"

namespace mopt::kernels::cpu {

class Conv2dWinograd {
 public:
  // Convs this kernel computes: 3x3, stride 1, dilation 1, groups 1, and wide enough (Cin and
  // Cout >= 16) for the transforms to pay.
  static bool applies(const reference::Conv2dParams& p);

  // p: the maximum shapes; w: OHWI weights.
  Conv2dWinograd(const reference::Conv2dParams& p, const float* w, Isa isa);
  size_t scratch_bytes() const;
  // p.n may be smaller than at construction; scratch holds scratch_bytes().
  void run(const reference::Conv2dParams& p, const float* x, const float* bias,
           const float* residual, float* y, int num_threads, float* scratch) const;

  // Tiles per block: one block's transformed input and products stay in L2/L3.
  int64_t tiles_per_block() const { return block_; }

 private:
  reference::Conv2dParams p_;
  Isa isa_;
  GemmKernel g_;
  std::vector<PackedB> packed_;  // one per element of the 6x6 tile: U[xi] as [Cout][Cin]
  std::vector<float> zeros_;     // Cin zeros: the padding pixels of a patch
  int64_t block_ = 0;
  int max_threads_ = 1;
};

namespace detail {
// One ISA's transforms (conv2d_winograd_impl.h). Tiles [t0, t0 + count) of image-wide tile order.
struct WinogradBlock {
  const reference::Conv2dParams* p;
  const float* x;
  const float* zeros;
  int64_t t0, count;  // first tile, tiles in this block
  int64_t tiles_w, tiles_per_image;
  float* v;  // [36][block][cin]
  float* m;  // [36][block][cout]
  int64_t block;
};
MOPT_DECLARE_ISA_VARIANTS(void, winograd_input, (const WinogradBlock& b));
// y = A^T m A + bias for every tile of the block (outputs past oh/ow dropped); the activation and
// residual are applied by the caller.
MOPT_DECLARE_ISA_VARIANTS(void, winograd_output,
                          (const WinogradBlock& b, const float* bias, float* y));
}  // namespace detail

}  // namespace mopt::kernels::cpu
