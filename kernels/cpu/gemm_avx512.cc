// AVX-512 GEMM micro-kernel: 12 rows x 32 columns (24 zmm accumulators), 12 x 16 for the last
// narrow panel.
#include "kernels/cpu/gemm.h"
#include "kernels/cpu/gemm_ukernel.h"
#include "kernels/cpu/gemm_vec_avx512.h"

namespace {

void ukernel_avx512(int mr, int nr, int64_t kc, const float* a, int64_t lda, const float* b,
                    float* c, int64_t ldc, bool first, const mopt::kernels::cpu::Epilogue* epi) {
  if (nr > 16)
    ukernel_rows<V16, 2>(mr, kc, a, lda, b, 32, c, ldc, nr, first, epi);
  else
    ukernel_rows<V16, 1>(mr, kc, a, lda, b, 16, c, ldc, nr, first, epi);
}

}  // namespace

namespace mopt::kernels::cpu {

GemmKernel gemm_kernel_avx512() { return {12, 32, 16, ukernel_avx512}; }

}  // namespace mopt::kernels::cpu
