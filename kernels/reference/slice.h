// Reference Slice: y = x[begin[0]:end[0], ..., begin[r-1]:end[r-1]] (end exclusive), any rank.
#pragma once

#include <cstddef>
#include <cstdint>

namespace mopt::kernels::reference {

constexpr int kMaxSliceRank = 8;

struct SliceParams {
  int rank = 0;
  int64_t in_shape[kMaxSliceRank] = {};
  int64_t begin[kMaxSliceRank] = {};
  int64_t end[kMaxSliceRank] = {};
  size_t element_size = 4;
};

void slice(const SliceParams& p, const void* x, void* y);

}  // namespace mopt::kernels::reference
