#include "kernels/cpu/add.h"

#include <algorithm>

#include "kernels/cpu/activations.h"
#include "kernels/cpu/add_impl.h"

namespace mopt::kernels::cpu {

namespace detail {
void add_chunk_scalar(const float* a, const float* b, float* y, int64_t count, Activation act,
                      float slope) {
  add_impl(a, b, y, count, act, slope);
}
}  // namespace detail

void add(Isa isa, const float* a, const float* b, float* y, int64_t count, Activation act,
         float slope, int num_threads) {
  constexpr int64_t kChunk = 16384;
  const auto fn =
      IsaVariants<decltype(&detail::add_chunk_scalar)>{
          detail::add_chunk_scalar, detail::add_chunk_avx2, detail::add_chunk_avx512}
          .at(isa);
#pragma omp parallel for num_threads(num_threads) schedule(static)
  for (int64_t i = 0; i < count; i += kChunk) {
    int64_t n = std::min(kChunk, count - i);
    fn(a + i, b + i, y + i, n, act, slope);
    if (act == Activation::Sigmoid) activate_inplace(isa, y + i, n, act, slope);
  }
}

}  // namespace mopt::kernels::cpu
