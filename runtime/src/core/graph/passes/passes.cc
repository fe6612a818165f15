#include "core/graph/passes/passes.h"

#include <algorithm>

#include "core/graph/validate.h"

namespace mopt {

namespace passes {

std::vector<std::vector<int>> consumers(const Graph& graph) {
  std::vector<std::vector<int>> c(graph.tensors.size());
  for (size_t i = 0; i < graph.nodes.size(); ++i)
    for (int t : graph.nodes[i].inputs)
      if (t >= 0) c[t].push_back(static_cast<int>(i));
  return c;
}

bool is_graph_output(const Graph& graph, int tensor) {
  return std::find(graph.output_tensors.begin(), graph.output_tensors.end(), tensor) !=
         graph.output_tensors.end();
}

void erase_nodes(Graph& graph, const std::vector<bool>& dead) {
  std::vector<Node> kept;
  kept.reserve(graph.nodes.size());
  for (size_t i = 0; i < graph.nodes.size(); ++i)
    if (!dead[i]) kept.push_back(std::move(graph.nodes[i]));
  graph.nodes = std::move(kept);
}

}  // namespace passes

void optimize_graph(Graph& graph) {
  fold_batch_norm(graph);
  fuse_activation(graph);
  fuse_residual(graph);
  check_shapes(graph);
}

}  // namespace mopt
