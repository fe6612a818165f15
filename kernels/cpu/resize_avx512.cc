// Bilinear resize rows compiled for AVX512 (see resize_impl.h).
#include "kernels/cpu/resize.h"
#include "kernels/cpu/resize_impl.h"

namespace mopt::kernels::cpu::detail {

void bilinear_row_avx512(const ResizeParams& p, const BilinearTables& t, const float* x, float* y,
                         int64_t n, int64_t oy) {
  bilinear_row_impl(p, t, x, y, n, oy);
}

}  // namespace mopt::kernels::cpu::detail
