// Fast Linear: y [N, M] = act(x [N, K] * w[M, K]^T + bias), a GEMM with the weights packed once
// (gemm.h).
#pragma once

#include "kernels/cpu/gemm.h"
#include "kernels/reference/linear.h"

namespace mopt::kernels::cpu {

class LinearGemm {
 public:
  LinearGemm(const reference::LinearParams& p, const float* w, Isa isa)
      : g_(gemm_kernel(isa, p.m)), packed_(pack_b(w, p.m, p.k, p.k, g_)) {}
  void run(const reference::LinearParams& p, const float* x, const float* bias, float* y,
           int num_threads) const {
    if (p.n <= 0) return;
    gemm(g_, p.n, x, p.k, packed_, bias, nullptr, 0, y, p.m, p.act, p.leaky_slope, num_threads);
  }

 private:
  GemmKernel g_;
  PackedB packed_;
};

}  // namespace mopt::kernels::cpu
