#include "kernels/cpu/depthwise_conv2d_impl.h"
#include "kernels/cpu/gemm_vec_avx512.h"

namespace mopt::kernels::cpu {

void depthwise_row_avx512(const DepthwiseArgs& a, int64_t n, int64_t oy, int64_t ox_begin,
                          int64_t ox_end) {
  dw_row_dispatch<V16>(a, n, oy, ox_begin, ox_end);
}

}  // namespace mopt::kernels::cpu
