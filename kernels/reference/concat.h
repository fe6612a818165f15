// Reference Concat along one axis. Every tensor is viewed as [outer, axis, inner].
#pragma once

#include <cstddef>
#include <cstdint>

namespace mopt::kernels::reference {

struct ConcatParams {
  int64_t outer = 1;        // product of the dimensions before the axis
  int64_t inner = 1;        // product of the dimensions after the axis
  size_t element_size = 4;  // bytes per element (f32 or i32)
  int num_inputs = 0;
};

// inputs[k] has axis extent axis_sizes[k]; y has their sum.
void concat(const ConcatParams& p, const void* const* inputs, const int64_t* axis_sizes, void* y);

}  // namespace mopt::kernels::reference
