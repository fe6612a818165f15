#include "kernels/cpu/concat.h"

#include <cstring>

#include "mopt/thread_pool.h"

namespace mopt::kernels::cpu {

void concat(const reference::ConcatParams& p, const void* const* inputs, const int64_t* axis_sizes,
            void* y, int num_threads) {
  int64_t total = 0;
  for (int k = 0; k < p.num_inputs; ++k) total += axis_sizes[k];
  const int64_t row_bytes = total * p.inner * static_cast<int64_t>(p.element_size);
  auto* out = static_cast<unsigned char*>(y);
  parallel_for(p.outer, num_threads, [&](int64_t o) {
    unsigned char* dst = out + o * row_bytes;
    for (int k = 0; k < p.num_inputs; ++k) {
      const size_t bytes = static_cast<size_t>(axis_sizes[k] * p.inner) * p.element_size;
      std::memcpy(dst, static_cast<const unsigned char*>(inputs[k]) + o * bytes, bytes);
      dst += bytes;
    }
  });
}

}  // namespace mopt::kernels::cpu
