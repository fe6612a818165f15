// Reading and writing .mopt files (graphs/README.md). Reading verifies the FlatBuffers structure
// and converts it to the in-memory Graph, checking indices, dtypes, dimensions and buffer sizes;
// graph/validate.h checks the rest.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/graph/graph.h"

namespace mopt::format {

// Version 2 added GraphInput.projection; version 1 files still load.
constexpr uint32_t kFormatVersion = 2;
constexpr uint32_t kOldestFormatVersion = 1;
// Dimensions and element counts above these are rejected as corrupt (and can't overflow size_t
// products).
constexpr int64_t kMaxDim = int64_t{1} << 31;
constexpr int64_t kMaxElements = int64_t{1} << 36;
constexpr int kMaxRank = 8;

// A read-only memory mapping of a file (or an aligned copy of bytes). Constants point into it.
class MappedFile {
 public:
  static std::shared_ptr<MappedFile> open(const std::string& path);
  static std::shared_ptr<MappedFile> copy_of(const void* data, size_t size);
  ~MappedFile();
  const uint8_t* data() const { return data_; }
  size_t size() const { return size_; }

 private:
  MappedFile() = default;
  const uint8_t* data_ = nullptr;
  size_t size_ = 0;
  bool mapped_ = false;
  std::vector<uint8_t> copy_storage_;
};

// What the weight checksums (Buffer.crc32) of a read found.
struct WeightCheck {
  int64_t buffers = 0;   // constant buffers used by tensors
  int64_t verified = 0;  // of those, the ones with a checksum (all checked and matching)
  uint64_t bytes = 0;    // bytes hashed
  bool skipped = false;  // verification was turned off
  double ms = 0;         // wall time of the hashing
};

// Verifies and converts. `name` (the file path) prefixes every error message. The Graph's constants
// point into `bytes`, which must outlive it. With `verify_weights`, every buffer that carries a
// CRC-32 is hashed (in parallel) and a mismatch is an error naming the tensor; buffers without one
// are accepted.
Graph read_graph(const uint8_t* bytes, size_t size, const std::string& name,
                 bool verify_weights = true, WeightCheck* check = nullptr);

// Serialises a Graph (constants included, each with its CRC-32) to .mopt bytes. `version` is only
// changed by tests.
std::vector<uint8_t> write_graph(const Graph& graph, uint32_t version = kFormatVersion);
// write_graph to `path`, atomically (temp file + rename).
void save_graph(const Graph& graph, const std::string& path);

}  // namespace mopt::format
