// Runs a Model on one frame at a time. A Session owns its arena (allocated once, reused every run)
// and is not re-entrant: use one per thread.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "mopt/model.h"
#include "mopt/tensor.h"
#include "mopt/thread_pool.h"

namespace mopt {

struct SessionOptions {
  // Kernel threads, the caller's included; 0 = every core (OMP_NUM_THREADS caps it).
  int num_threads = 0;
  // How long an idle kernel thread polls for the next node's work before it sleeps, in
  // microseconds (0: sleep at once, like ONNX Runtime's allow_spinning = 0). Sessions with the same
  // threads and spin share one ThreadPool (mopt/thread_pool.h).
  int spin_us = kDefaultSpinMicroseconds;
};

// Per-node timings of one profiled run.
struct NodeProfile {
  std::string name;
  std::string op;
  std::string output_shape;
  double start_ms = 0;  // from the start of the run
  double ms = 0;
  double flops = 0;
  double bytes = 0;  // bytes read and written
};

class Session {
 public:
  explicit Session(std::shared_ptr<const Model> model, const SessionOptions& options = {});
  ~Session();
  Session(const Session&) = delete;
  Session& operator=(const Session&) = delete;

  const Model& model() const { return *model_; }

  // The input buffer to fill before run(): dense, in the input's shape (NHWC).
  float* input_data(const std::string& name);
  TensorView input(const std::string& name) const;
  // Copies `count` floats into the named input; throws if the count differs from the input's size.
  void set_input(const std::string& name, const float* data, size_t count);

  // Runs every node. With a profile vector, records one entry per node.
  void run(std::vector<NodeProfile>* profile = nullptr);

  // A graph output (or any named activation that the plan keeps alive: outputs only) after run().
  TensorView output(const std::string& name) const;

 private:
  struct Impl;
  std::shared_ptr<const Model> model_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace mopt
