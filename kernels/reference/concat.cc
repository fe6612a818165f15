#include "kernels/reference/concat.h"

namespace mopt::kernels::reference {

void concat(const ConcatParams& p, const void* const* inputs, const int64_t* axis_sizes, void* y) {
  int64_t total = 0;
  for (int k = 0; k < p.num_inputs; ++k) total += axis_sizes[k];
  auto* out = static_cast<unsigned char*>(y);
  const int64_t es = static_cast<int64_t>(p.element_size);
  for (int64_t o = 0; o < p.outer; ++o) {
    int64_t offset = 0;
    for (int k = 0; k < p.num_inputs; ++k) {
      const auto* in = static_cast<const unsigned char*>(inputs[k]);
      for (int64_t a = 0; a < axis_sizes[k]; ++a)
        for (int64_t i = 0; i < p.inner; ++i)
          for (int64_t b = 0; b < es; ++b)
            out[((o * total + offset + a) * p.inner + i) * es + b] =
                in[((o * axis_sizes[k] + a) * p.inner + i) * es + b];
      offset += axis_sizes[k];
    }
  }
}

}  // namespace mopt::kernels::reference
