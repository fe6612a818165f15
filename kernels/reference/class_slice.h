// Reference ClassSlice: the slice_size-wide slice of x that belongs to each detection's class.
#pragma once

#include <cstdint>

namespace mopt::kernels::reference {

// x [D, slice_size * num_thing], classes [D] in [0, num_thing) -> out [D, slice_size].
void class_slice(const float* x, const int32_t* classes, int64_t num_det, int slice_size,
                 int num_thing, float* out);

}  // namespace mopt::kernels::reference
