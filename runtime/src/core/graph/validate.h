// Semantic validation of a Graph read from a file: producers and consumers, acyclicity (nodes are
// re-ordered topologically), op types, and shape inference checked against the declared tensor
// shapes.
#pragma once

#include "core/graph/graph.h"

namespace mopt {

// Throws mopt::Error naming graph.info.path, the node (name and op type) or tensor, and the
// problem.
void validate_graph(Graph& graph);

// Runs each node's shape inference (graph must be topologically sorted) and returns nothing; throws
// on mismatch with the declared shapes. Used again after passes.
void check_shapes(const Graph& graph);

}  // namespace mopt
