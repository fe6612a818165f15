// The in-memory graph (IR): tensors, nodes in execution order, and metadata. Built from a verified
// file by format/loader, checked by graph/validate, rewritten by the passes in graph/passes/.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/graph/attributes.h"
#include "mopt/model.h"
#include "mopt/tensor.h"

namespace mopt {

struct TensorInfo {
  std::string name;
  DType dtype = DType::F32;
  std::vector<int64_t> shape;  // maximum shape for a variable dimension
  int variable_dim = -1;
  // Constant data: points into the mapped file or into `owned` (after a pass rewrote it). nullptr
  // for activations.
  const void* data = nullptr;
  std::shared_ptr<std::vector<float>> owned;

  bool is_constant() const { return data != nullptr; }
  int64_t num_elements() const;
  size_t num_bytes() const;
  const float* f32() const { return static_cast<const float*>(data); }
};

struct Node {
  std::string name;
  OpType op = OpType::Relu;
  Attributes attrs;
  std::vector<int> inputs;  // tensor indices; -1 = an absent optional input
  std::vector<int> outputs;
};

class Graph {
 public:
  std::vector<TensorInfo> tensors;
  std::vector<Node> nodes;  // in execution order (topologically sorted at load)
  std::vector<int> input_tensors;
  std::vector<int> output_tensors;
  ModelInfo info;  // metadata; info.inputs/outputs mirror input_tensors/output_tensors

  // Adds a constant f32 tensor owning `values`; returns its index.
  int add_constant(const std::string& name, std::vector<int64_t> shape, std::vector<float> values);
  int find_tensor(const std::string& name) const;  // -1 if absent
  // "node 'name' (Op)": the prefix of every message about a node.
  std::string describe(const Node& node) const;
  // Number of nodes reading each tensor (graph outputs count as a reader).
  std::vector<int> consumer_counts() const;
};

}  // namespace mopt
