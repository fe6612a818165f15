// Fast ConvTranspose2d (NHWC, weights [Cout, KH, KW, Cin]), any kernel size and stride.
// Output-stationary: the output pixels of one row that share a phase (ox mod stride) read
// consecutive input pixels through the same taps, so each phase is an implicit GEMM with the
// packed-B micro-kernels of gemm.h (no scatter, no atomics, no col2im buffer). When the kernel
// equals the stride and nothing is cropped (the mask head's 2x2 stride 2), every output pixel has
// exactly one source pixel and tap, so the layer is one GEMM [n*h*w, cin] x [cin, taps*cout] with
// full row tiles, each block written out to its taps' pixels.
#pragma once

#include <cstddef>

#include "kernels/cpu/gemm.h"
#include "kernels/reference/conv_transpose2d.h"

namespace mopt::kernels::cpu {

class ConvTranspose2dGemm {
 public:
  ConvTranspose2dGemm(const reference::ConvTranspose2dParams& p, const float* w, Isa isa);
  size_t scratch_bytes() const;
  void run(const reference::ConvTranspose2dParams& p, const float* x, const float* bias, float* y,
           int num_threads, float* scratch) const;

 private:
  reference::ConvTranspose2dParams p_;
  GemmKernel g_;
  PackedB packed_;  // K = taps * cin (tap-major), N = cout; or K = cin, N = taps * cout (one_tap_)
  bool one_tap_ = false;
  int max_threads_ = 1;

  void run_one_tap(const reference::ConvTranspose2dParams& p, const float* x, const float* bias,
                   float* y, int threads, float* scratch) const;
};

}  // namespace mopt::kernels::cpu
