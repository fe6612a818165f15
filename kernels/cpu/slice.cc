#include "kernels/cpu/slice.h"

#include <cstring>

#include "mopt/thread_pool.h"

namespace mopt::kernels::cpu {

void slice(const reference::SliceParams& p, const void* x, void* y, int num_threads) {
  // k = the innermost dimension not taken whole; a run covers it (its slice) and every dimension
  // after it.
  int k = p.rank - 1;
  while (k > 0 && p.begin[k] == 0 && p.end[k] == p.in_shape[k]) --k;
  int64_t run = 1, in_stride_k = 1;
  for (int d = p.rank - 1; d > k; --d) run *= p.in_shape[d], in_stride_k *= p.in_shape[d];
  run *= p.end[k] - p.begin[k];
  int64_t runs = 1;
  for (int d = 0; d < k; ++d) runs *= p.end[d] - p.begin[d];
  const auto* in = static_cast<const unsigned char*>(x);
  auto* out = static_cast<unsigned char*>(y);
  const size_t es = p.element_size;
  parallel_for(runs, num_threads, [&](int64_t r) {
    // Decode the run's index over dimensions 0..k-1 into an input offset.
    int64_t rest = r, offset = p.begin[k] * in_stride_k, stride = in_stride_k * p.in_shape[k];
    for (int d = k - 1; d >= 0; --d) {
      int64_t extent = p.end[d] - p.begin[d];
      offset += (p.begin[d] + rest % extent) * stride;
      rest /= extent;
      stride *= p.in_shape[d];
    }
    std::memcpy(out + r * run * es, in + offset * es, static_cast<size_t>(run) * es);
  });
}

}  // namespace mopt::kernels::cpu
