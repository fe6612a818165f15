// Eigen's plain GEMM, compiled with the including unit's ISA flags (the yardstick of the conv
// benchmarks). Eigen's templates would have the same names as the baseline instantiations elsewhere
// in the library (an ODR clash the linker resolves arbitrarily), so each unit renames Eigen's
// namespace after its ISA.
#pragma once

#include <cmath>
#include <complex>
#include <cstdint>
#include <cstdlib>

#define Eigen MOPT_ISA_SUFFIX(mopt_eigen)
#include <Eigen/Core>

#include "kernels/cpu/gemm_eigen.h"

namespace mopt::kernels::cpu {
void MOPT_ISA_SUFFIX(eigen_gemm)(int64_t m, int64_t n, int64_t k, const float* a, const float* b,
                                 float* c, int num_threads) {
  using Mat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  Eigen::Map<const Mat> A(a, m, k), B(b, k, n);
  Eigen::Map<Mat> C(c, m, n);
  Eigen::setNbThreads(num_threads);
  C.noalias() = A * B;
}
}  // namespace mopt::kernels::cpu
