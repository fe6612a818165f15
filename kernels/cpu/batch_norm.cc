#include "kernels/cpu/batch_norm.h"

#include <algorithm>

#include "kernels/cpu/activations.h"
#define MOPT_ISA_SUFFIX(name) name##_scalar
#include "kernels/cpu/batch_norm_impl.h"
#undef MOPT_ISA_SUFFIX
#include "mopt/thread_pool.h"

namespace mopt::kernels::cpu {

void batch_norm(Isa isa, const float* x, float* y, int64_t rows, int64_t channels,
                const float* scale, const float* shift, Activation act, float slope,
                int num_threads) {
  if (rows <= 0 || channels <= 0) return;
  // Blocks of about 16K elements per task.
  const int64_t block = std::max<int64_t>(1, 16384 / channels);
  const int64_t blocks = (rows + block - 1) / block;
  const auto rows_fn = MOPT_ISA_VARIANTS(detail::batch_norm_rows).at(isa);
  parallel_for(blocks, num_threads, [&](int64_t b) {
    int64_t r0 = b * block, nr = std::min(block, rows - r0);
    rows_fn(x + r0 * channels, y + r0 * channels, nr, channels, scale, shift, act, slope);
    if (act == Activation::Sigmoid)
      activate_inplace(isa, y + r0 * channels, nr * channels, act, slope);
  });
}

}  // namespace mopt::kernels::cpu
