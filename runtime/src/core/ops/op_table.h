#pragma once

#include <array>

#include "core/ops/op.h"

namespace mopt {

// Filled by the register_ops_<file> functions: one entry per OpType.
struct OpTable {
  std::array<const OpDef*, static_cast<size_t>(OpType::Count)> defs{};
  void add(const OpDef& def);
};

}  // namespace mopt
