#include "core/graph/passes/passes.h"

namespace mopt {

namespace {

// The fused-activation slot of ops that have one and can take an activation after them, or nullptr.
FusedActivation* activation_slot(Node& node) {
  switch (node.op) {
    case OpType::Conv2d:
      // With a residual the activation sits before the add; a later activation can't join it.
      return node.inputs.size() > 3 && node.inputs[3] >= 0 ? nullptr
                                                           : &std::get<Conv2dAttrs>(node.attrs).act;
    case OpType::ConvTranspose2d:
      return &std::get<ConvTranspose2dAttrs>(node.attrs).act;
    case OpType::Linear:
      return &std::get<LinearAttrs>(node.attrs).act;
    case OpType::Add:
      return &std::get<AddAttrs>(node.attrs).act;
    case OpType::BatchNorm:
      return &std::get<BatchNormAttrs>(node.attrs).act;
    default:
      return nullptr;
  }
}

bool as_activation(const Node& node, FusedActivation& out) {
  switch (node.op) {
    case OpType::Relu:
      out = {Activation::Relu, 0.f};
      return true;
    case OpType::LeakyRelu:
      out = {Activation::LeakyRelu, std::get<LeakyReluAttrs>(node.attrs).slope};
      return true;
    case OpType::Sigmoid:
      out = {Activation::Sigmoid, 0.f};
      return true;
    default:
      return false;
  }
}

}  // namespace

int fuse_activation(Graph& graph) {
  auto consumers = passes::consumers(graph);
  std::vector<bool> dead(graph.nodes.size(), false);
  int rewrites = 0;
  for (size_t i = 0; i < graph.nodes.size(); ++i) {
    if (dead[i]) continue;
    FusedActivation* slot = activation_slot(graph.nodes[i]);
    if (slot == nullptr || slot->kind != Activation::None) continue;
    const int out = graph.nodes[i].outputs[0];
    if (consumers[out].size() != 1 || passes::is_graph_output(graph, out)) continue;
    const int act_index = consumers[out][0];
    FusedActivation act;
    if (!as_activation(graph.nodes[act_index], act)) continue;
    *slot = act;
    graph.nodes[i].outputs[0] = graph.nodes[act_index].outputs[0];
    dead[act_index] = true;
    ++rewrites;
  }
  passes::erase_nodes(graph, dead);
  return rewrites;
}

}  // namespace mopt
