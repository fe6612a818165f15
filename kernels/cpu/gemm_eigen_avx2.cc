// Eigen is compiled here with this file's ISA flags. Its templates would have the same names as the
// baseline instantiations elsewhere in the library (an ODR clash the linker resolves arbitrarily),
// so the namespace is renamed for this translation unit.
#include <cmath>
#include <complex>
#include <cstdlib>
#define Eigen mopt_eigen_avx2
#include <Eigen/Core>

#include "kernels/cpu/gemm_eigen.h"

namespace mopt::kernels::cpu {

void eigen_gemm_avx2(int64_t m, int64_t n, int64_t k, const float* a, const float* b, float* c,
                     int num_threads) {
  using Mat = mopt_eigen_avx2::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  mopt_eigen_avx2::Map<const Mat> A(a, m, k), B(b, k, n);
  mopt_eigen_avx2::Map<Mat> C(c, m, n);
  mopt_eigen_avx2::setNbThreads(num_threads);
  C.noalias() = A * B;
}

}  // namespace mopt::kernels::cpu
