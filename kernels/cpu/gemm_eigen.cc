#include "kernels/cpu/gemm_eigen.h"

#include <Eigen/Core>

namespace mopt::kernels::cpu {

namespace {

void eigen_gemm_scalar(int64_t m, int64_t n, int64_t k, const float* a, const float* b, float* c,
                       int num_threads) {
  using Mat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  Eigen::Map<const Mat> A(a, m, k), B(b, k, n);
  Eigen::Map<Mat> C(c, m, n);
  Eigen::setNbThreads(num_threads);
  C.noalias() = A * B;
}

}  // namespace

void eigen_gemm(Isa isa, int64_t m, int64_t n, int64_t k, const float* a, const float* b, float* c,
                int num_threads) {
  IsaVariants<decltype(&eigen_gemm_scalar)>{eigen_gemm_scalar, eigen_gemm_avx2, eigen_gemm_avx512}
      .at(isa)(m, n, k, a, b, c, num_threads);
}

}  // namespace mopt::kernels::cpu
