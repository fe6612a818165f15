#include "kernels/reference/class_slice.h"

namespace mopt::kernels::reference {

void class_slice(const float* x, const int32_t* classes, int64_t num_det, int slice_size,
                 int num_thing, float* out) {
  for (int64_t d = 0; d < num_det; ++d)
    for (int s = 0; s < slice_size; ++s)
      out[d * slice_size + s] =
          x[(d * num_thing + classes[d]) * static_cast<int64_t>(slice_size) + s];
}

}  // namespace mopt::kernels::reference
