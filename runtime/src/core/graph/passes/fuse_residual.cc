#include "core/graph/passes/passes.h"

namespace mopt {

int fuse_residual(Graph& graph) {
  auto consumers = passes::consumers(graph);
  std::vector<int> producer(graph.tensors.size(), -1);
  for (size_t i = 0; i < graph.nodes.size(); ++i)
    for (int o : graph.nodes[i].outputs) producer[o] = static_cast<int>(i);
  std::vector<bool> dead(graph.nodes.size(), false);
  int rewrites = 0;
  for (size_t a = 0; a < graph.nodes.size(); ++a) {
    Node& add = graph.nodes[a];
    if (add.op != OpType::Add || std::get<AddAttrs>(add.attrs).act.kind != Activation::None)
      continue;
    for (int side = 0; side < 2; ++side) {
      const int summand = add.inputs[side];
      const int other = add.inputs[1 - side];
      const int c = producer[summand];
      if (c < 0 || dead[c] || graph.nodes[c].op != OpType::Conv2d) continue;
      if (consumers[summand].size() != 1 || passes::is_graph_output(graph, summand)) continue;
      Node& conv = graph.nodes[c];
      if (conv.inputs.size() > 3 && conv.inputs[3] >= 0) continue;
      if (other == summand) continue;
      // The fused conv runs at the Add's position, where both summands exist.
      Node fused = conv;
      fused.inputs.resize(4, -1);
      fused.inputs[3] = other;
      fused.outputs[0] = add.outputs[0];
      dead[c] = true;
      graph.nodes[a] = std::move(fused);
      ++rewrites;
      break;
    }
  }
  passes::erase_nodes(graph, dead);
  return rewrites;
}

}  // namespace mopt
