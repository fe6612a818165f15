// Eigen's plain GEMM, compiled per ISA: the yardstick the conv benchmarks print next to our
// kernels. C [m, n] = A [m, k] (row-major) * B [k, n] (row-major).
#pragma once

#include <cstdint>

#include "kernels/isa.h"

namespace mopt::kernels::cpu {

void eigen_gemm(Isa isa, int64_t m, int64_t n, int64_t k, const float* a, const float* b, float* c,
                int num_threads);
MOPT_DECLARE_ISA_VARIANTS(void, eigen_gemm,
                          (int64_t m, int64_t n, int64_t k, const float* a, const float* b,
                           float* c, int num_threads));

}  // namespace mopt::kernels::cpu
