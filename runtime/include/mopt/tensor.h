// Element types and read-only tensor views of the public API.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace mopt {

enum class DType : uint8_t { F32 = 0, BF16 = 1, I8 = 2, I32 = 3 };

size_t dtype_size(DType dtype);
const char* dtype_name(DType dtype);

// A view of a tensor owned by a Session. shape is the actual shape of the last run (a variable
// dimension, such as the detection count, holds the count of that run). Activations are NHWC.
struct TensorView {
  std::string name;
  DType dtype = DType::F32;
  std::vector<int64_t> shape;
  const void* data = nullptr;

  int64_t num_elements() const {
    int64_t n = 1;
    for (int64_t d : shape) n *= d;
    return n;
  }
  const float* f32() const { return static_cast<const float*>(data); }
  const int32_t* i32() const { return static_cast<const int32_t*>(data); }
};

std::string shape_to_string(const std::vector<int64_t>& shape);

}  // namespace mopt
