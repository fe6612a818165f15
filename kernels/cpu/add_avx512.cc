// Add compiled for AVX512 (see add_impl.h).
#include "kernels/cpu/add.h"
#include "kernels/cpu/add_impl.h"

namespace mopt::kernels::cpu::detail {

void add_chunk_avx512(const float* a, const float* b, float* y, int64_t count, Activation act,
                      float slope) {
  add_impl(a, b, y, count, act, slope);
}

}  // namespace mopt::kernels::cpu::detail
