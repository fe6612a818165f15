// Minimal .npy (NumPy format 1.0/2.0) reading and writing for float32 and int32 little-endian
// C-order arrays: golden fixtures and bench inputs.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace mopt::format {

struct NpyArray {
  std::string dtype;  // "<f4" or "<i4"
  std::vector<int64_t> shape;
  std::vector<uint8_t> bytes;
  std::vector<float> as_f32() const;    // int32 arrays are converted
  std::vector<int32_t> as_i32() const;  // float arrays are truncated
  int64_t num_elements() const;
};

// Throws mopt::Error naming the file on anything it can't read.
NpyArray read_npy(const std::string& path);
void write_npy(const std::string& path, const std::vector<int64_t>& shape, const float* data);
void write_npy(const std::string& path, const std::vector<int64_t>& shape, const int32_t* data);

}  // namespace mopt::format
