// Eigen is compiled here with this file's ISA flags. Its templates would have the same names as the
// baseline instantiations elsewhere in the library (an ODR clash the linker resolves arbitrarily),
// so the namespace is renamed for this translation unit. GCC 12 false positive on its own
// _mm512_undefined_ps (see gemm_vec_avx512.h).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
#include <cmath>
#include <complex>
#include <cstdlib>
#define Eigen mopt_eigen_avx512
#include <Eigen/Core>

#include "kernels/cpu/gemm_eigen.h"

namespace mopt::kernels::cpu {

void eigen_gemm_avx512(int64_t m, int64_t n, int64_t k, const float* a, const float* b, float* c,
                       int num_threads) {
  using Mat = mopt_eigen_avx512::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  mopt_eigen_avx512::Map<const Mat> A(a, m, k), B(b, k, n);
  mopt_eigen_avx512::Map<Mat> C(c, m, n);
  mopt_eigen_avx512::setNbThreads(num_threads);
  C.noalias() = A * B;
}

}  // namespace mopt::kernels::cpu
