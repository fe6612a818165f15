#include "kernels/cpu/add.h"

#include <algorithm>

#include "kernels/cpu/activations.h"
#include "kernels/cpu/add_impl.h"
#include "mopt/thread_pool.h"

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
  parallel_chunks(count, num_threads, kChunk, [&](int64_t i, int64_t end, int) {
    fn(a + i, b + i, y + i, end - i, act, slope);
    if (act == Activation::Sigmoid) activate_inplace(isa, y + i, end - i, act, slope);
  });
}

}  // namespace mopt::kernels::cpu
