#include "kernels/cpu/add.h"

#include <algorithm>

#include "kernels/cpu/activations.h"
#define MOPT_ISA_SUFFIX(name) name##_scalar
#include "kernels/cpu/add_impl.h"
#undef MOPT_ISA_SUFFIX
#include "mopt/thread_pool.h"

namespace mopt::kernels::cpu {

void add(Isa isa, const float* a, const float* b, float* y, int64_t count, Activation act,
         float slope, int num_threads) {
  constexpr int64_t kChunk = 16384;
  const auto fn = MOPT_ISA_VARIANTS(detail::add_chunk).at(isa);
  parallel_chunks(count, num_threads, kChunk, [&](int64_t i, int64_t end, int) {
    fn(a + i, b + i, y + i, end - i, act, slope);
    if (act == Activation::Sigmoid) activate_inplace(isa, y + i, end - i, act, slope);
  });
}

}  // namespace mopt::kernels::cpu
