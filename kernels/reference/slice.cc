#include "kernels/reference/slice.h"

#include <cstring>

namespace mopt::kernels::reference {

void slice(const SliceParams& p, const void* x, void* y) {
  int64_t out_count = 1;
  for (int d = 0; d < p.rank; ++d) out_count *= p.end[d] - p.begin[d];
  const auto* in = static_cast<const unsigned char*>(x);
  auto* out = static_cast<unsigned char*>(y);
  // Walk every output element, decode its multi-index and gather the input element.
  for (int64_t o = 0; o < out_count; ++o) {
    int64_t rest = o, in_index = 0, stride = 1;
    for (int d = p.rank - 1; d >= 0; --d) {
      int64_t extent = p.end[d] - p.begin[d];
      int64_t i = rest % extent;
      rest /= extent;
      in_index += (p.begin[d] + i) * stride;
      stride *= p.in_shape[d];
    }
    std::memcpy(out + o * p.element_size, in + in_index * p.element_size, p.element_size);
  }
}

}  // namespace mopt::kernels::reference
