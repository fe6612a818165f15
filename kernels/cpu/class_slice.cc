#include "kernels/cpu/class_slice.h"

#include <cstring>

#include "mopt/thread_pool.h"

namespace mopt::kernels::cpu {

void class_slice(const float* x, const int32_t* classes, int64_t num_det, int slice_size,
                 int num_thing, float* out, int num_threads) {
  // Tiny (D x 32 floats): threads only pay off for large D.
  parallel_for(num_det, num_det > 256 ? num_threads : 1, [&](int64_t d) {
    std::memcpy(out + d * slice_size,
                x + (d * num_thing + classes[d]) * static_cast<int64_t>(slice_size),
                sizeof(float) * slice_size);
  });
}

}  // namespace mopt::kernels::cpu
