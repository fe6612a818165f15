// Graph passes, run after validation. Each keeps the graph's outputs (tests/test_passes.cc checks
// them against the unoptimised graph) and keeps the name of the last tensor of a fused chain. Each
// returns the number of rewrites it made.
#pragma once

#include "core/graph/graph.h"

namespace mopt {

// Conv2d -> BatchNorm (single consumer): scale the weights, shift the bias, take over the BN's
// activation.
int fold_batch_norm(Graph& graph);
// Conv2d / ConvTranspose2d / Linear / Add / BatchNorm -> Relu / LeakyRelu / Sigmoid: fuse the
// activation.
int fuse_activation(Graph& graph);
// Conv2d -> Add (the conv's output is used only by the Add): the other summand becomes the conv's
// residual.
int fuse_residual(Graph& graph);

// All of the above, in order, then the shapes are checked again.
void optimize_graph(Graph& graph);

// Helpers shared by the passes.
namespace passes {
// For each tensor, the node indices that read it.
std::vector<std::vector<int>> consumers(const Graph& graph);
bool is_graph_output(const Graph& graph, int tensor);
// Removes the nodes flagged in `dead` (keeps the order of the others).
void erase_nodes(Graph& graph, const std::vector<bool>& dead);
}  // namespace passes

}  // namespace mopt
