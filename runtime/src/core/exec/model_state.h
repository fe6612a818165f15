// What a loaded Model holds: the mapped file, the optimised graph, the memory plan and one kernel
// per node.
#pragma once

#include <memory>
#include <vector>

#include "core/exec/planner.h"
#include "core/format/loader.h"
#include "core/graph/graph.h"
#include "core/ops/op.h"
#include "mopt/model.h"

namespace mopt {

struct ModelState {
  std::shared_ptr<format::MappedFile> file;
  Graph graph;
  MemoryPlan plan;
  KernelConfig config;
  std::vector<std::unique_ptr<OpKernel>> kernels;  // one per graph.nodes[i]
  std::vector<double> node_flops;
  size_t scratch_bytes = 0;
  double load_ms = 0;
  format::WeightCheck weights;  // what the weight checksums found at load
};

// A loaded model's state: for the runtime, its tools and tests, not part of the public API.
const ModelState& model_state(const Model& model);
ModelState& model_state(Model& model);

}  // namespace mopt
