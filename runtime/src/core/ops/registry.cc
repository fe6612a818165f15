#include <array>
#include <string>

#include "core/ops/op.h"
#include "core/ops/op_table.h"
#include "mopt/error.h"

namespace mopt {

#define MOPT_OP_FILE(file) void register_ops_##file(OpTable& table);
#include "ops_list.inc"
#undef MOPT_OP_FILE

namespace {

const OpTable& table() {
  static const OpTable t = [] {
    OpTable t{};
#define MOPT_OP_FILE(file) register_ops_##file(t);
#include "ops_list.inc"
#undef MOPT_OP_FILE
    return t;
  }();
  return t;
}

}  // namespace

void OpTable::add(const OpDef& def) { defs[static_cast<size_t>(def.type)] = &def; }

const OpDef& op_def(OpType type) {
  const OpDef* def = table().defs.at(static_cast<size_t>(type));
  if (def == nullptr)
    throw Error(std::string("op type ") + op_type_name(type) + " has no implementation");
  return *def;
}

}  // namespace mopt
