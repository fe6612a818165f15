// AVX2+FMA GEMM micro-kernel: 6 rows x 16 columns (12 ymm accumulators), 6 x 8 for the last narrow
// panel.
#include "kernels/cpu/gemm.h"
#include "kernels/cpu/gemm_ukernel.h"
#include "kernels/cpu/vec_avx2.h"

namespace {

void ukernel_avx2(int mr, int nr, int64_t kc, const float* a, int64_t lda, const float* b, float* c,
                  int64_t ldc, bool first, const mopt::kernels::cpu::Epilogue* epi) {
  if (nr > 8)
    ukernel_rows<V8, 2>(mr, kc, a, lda, b, 16, c, ldc, nr, first, epi);
  else
    ukernel_rows<V8, 1>(mr, kc, a, lda, b, 8, c, ldc, nr, first, epi);
}

}  // namespace

namespace mopt::kernels::cpu {

GemmKernel gemm_kernel_avx2(int64_t) { return {6, 16, 8, ukernel_avx2}; }

}  // namespace mopt::kernels::cpu
