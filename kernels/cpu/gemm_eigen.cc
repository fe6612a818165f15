#define MOPT_ISA_SUFFIX(name) name##_scalar
#include "kernels/cpu/gemm_eigen_impl.h"

namespace mopt::kernels::cpu {

void eigen_gemm(Isa isa, int64_t m, int64_t n, int64_t k, const float* a, const float* b, float* c,
                int num_threads) {
  MOPT_ISA_VARIANTS(eigen_gemm).at(isa)(m, n, k, a, b, c, num_threads);
}

}  // namespace mopt::kernels::cpu
