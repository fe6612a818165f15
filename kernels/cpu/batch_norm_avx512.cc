// BatchNorm rows compiled for AVX512 (see batch_norm_impl.h).
#include "kernels/cpu/batch_norm.h"
#include "kernels/cpu/batch_norm_impl.h"

namespace mopt::kernels::cpu::detail {

void batch_norm_rows_avx512(const float* x, float* y, int64_t rows, int64_t channels,
                            const float* scale, const float* shift, Activation act, float slope) {
  batch_norm_rows_impl(x, y, rows, channels, scale, shift, act, slope);
}

}  // namespace mopt::kernels::cpu::detail
