// The memory plan: one arena for all activations. Lifetimes come from the node order; buffers are
// placed greedily, largest first, at the lowest offset free for their whole lifetime; elementwise
// ops write in place when their input dies at that node.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "core/graph/graph.h"

namespace mopt {

struct MemoryPlan {
  static constexpr size_t kNoOffset = SIZE_MAX;
  std::vector<size_t> offsets;  // per tensor; kNoOffset for constants and unused tensors
  size_t arena_bytes = 0;
  size_t activation_bytes = 0;  // sum of all activation sizes (no sharing)
  int in_place = 0;             // outputs that share their input's buffer
};

// `in_place_input(node)` gives the input index a node's output may overwrite, or -1.
MemoryPlan plan_memory(const Graph& graph, const std::vector<int>& in_place_input);

}  // namespace mopt
