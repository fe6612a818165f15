// AVX-512 GEMM micro-kernels: 12 x 32, 8 x 48 or 6 x 64 (24 zmm accumulators); narrower last
// panels.
#include "kernels/cpu/gemm.h"
#include "kernels/cpu/gemm_ukernel.h"
#include "kernels/cpu/gemm_vec_avx512.h"

namespace {

void ukernel_avx512(int mr, int nr, int64_t kc, const float* a, int64_t lda, const float* b,
                    float* c, int64_t ldc, bool first, const mopt::kernels::cpu::Epilogue* epi) {
  // The panel holds ceil(nr / 16) vectors per k.
  switch ((nr + 15) / 16) {
    case 1:
      ukernel_rows<V16, 1>(mr, kc, a, lda, b, 16, c, ldc, nr, first, epi);
      break;
    case 2:
      ukernel_rows<V16, 2>(mr, kc, a, lda, b, 32, c, ldc, nr, first, epi);
      break;
    case 3:
      ukernel_rows<V16, 3>(mr, kc, a, lda, b, 48, c, ldc, nr, first, epi);
      break;
    default:
      ukernel_rows<V16, 4>(mr, kc, a, lda, b, 64, c, ldc, nr, first, epi);
      break;
  }
}

}  // namespace

namespace mopt::kernels::cpu {

// Every shape keeps 24 zmm accumulators: 12 x 32, 8 x 48 or 6 x 64. A layer that fits one panel
// takes the narrowest that covers it (so A is read once, e.g. 40 columns = one 48-wide panel);
// wider layers take 32 unless 48 divides them exactly (240 = 5 x 48).
GemmKernel gemm_kernel_avx512(int64_t n) {
  if (n <= 32) return {12, 32, 16, ukernel_avx512};
  if (n <= 48) return {8, 48, 16, ukernel_avx512};
  if (n <= 64) return {6, 64, 16, ukernel_avx512};
  if (n % 32 != 0 && n % 48 == 0) return {8, 48, 16, ukernel_avx512};
  return {12, 32, 16, ukernel_avx512};
}

}  // namespace mopt::kernels::cpu
