#include "mopt/session.h"

#include <sys/mman.h>

#include <chrono>
#include <cstdlib>
#include <cstring>

#include "core/exec/model_state.h"
#include "mopt/error.h"

namespace mopt {

namespace {

struct AlignedFree {
  void operator()(void* p) const { std::free(p); }
};

// Allocated once per session, advised for huge pages and touched, so run() never page-faults.
std::unique_ptr<uint8_t, AlignedFree> allocate_touched(size_t bytes) {
  constexpr size_t kHugePage = 2 << 20;
  size_t size = std::max<size_t>((bytes + kHugePage - 1) / kHugePage * kHugePage, kHugePage);
  void* p = std::aligned_alloc(kHugePage, size);
  if (!p) throw Error("cannot allocate a " + std::to_string(bytes) + "-byte arena");
  madvise(p, size, MADV_HUGEPAGE);
  std::memset(p, 0, size);
  return std::unique_ptr<uint8_t, AlignedFree>(static_cast<uint8_t*>(p));
}

}  // namespace

struct Session::Impl {
  const ModelState* state = nullptr;
  std::unique_ptr<uint8_t, AlignedFree> arena;
  std::unique_ptr<uint8_t, AlignedFree> scratch;
  std::vector<TensorData> tensors;
  // Per node, prepared once: pointers to its inputs and outputs.
  std::vector<std::vector<const TensorData*>> node_inputs;
  std::vector<std::vector<TensorData*>> node_outputs;
  // Per node: the input whose leading dim an output with a variable dim follows (or -1).
  std::vector<int> variable_source;
  RunContext ctx;
  std::shared_ptr<ThreadPool> pool;

  int tensor_index(const std::string& name, const char* what) const {
    int t = state->graph.find_tensor(name);
    if (t < 0)
      throw Error(state->graph.info.path + ": no " + std::string(what) + " named '" + name + "'");
    return t;
  }
};

Session::Session(std::shared_ptr<const Model> model, const SessionOptions& options)
    : model_(std::move(model)), impl_(std::make_unique<Impl>()) {
  if (!model_) throw Error("Session: null model");
  Impl& s = *impl_;
  s.state = &model_state(*model_);
  const Graph& g = s.state->graph;
  s.arena = allocate_touched(s.state->plan.arena_bytes);
  s.scratch = allocate_touched(s.state->scratch_bytes);
  if (options.spin_us < 0) throw Error("SessionOptions: spin_us must be >= 0");
  s.pool = shared_thread_pool(options.num_threads, options.spin_us);
  s.ctx.num_threads = s.pool->threads();
  s.ctx.scratch = reinterpret_cast<float*>(s.scratch.get());
  s.ctx.scratch_bytes = s.state->scratch_bytes;

  s.tensors.resize(g.tensors.size());
  for (size_t i = 0; i < g.tensors.size(); ++i) {
    const TensorInfo& t = g.tensors[i];
    TensorData& d = s.tensors[i];
    d.dtype = t.dtype;
    d.shape = t.shape;
    if (t.is_constant()) {
      d.data = const_cast<void*>(t.data);
    } else if (s.state->plan.offsets[i] != MemoryPlan::kNoOffset) {
      d.data = s.arena.get() + s.state->plan.offsets[i];
    }
  }
  for (const Node& n : g.nodes) {
    std::vector<const TensorData*> ins;
    int source = -1;
    for (int t : n.inputs) {
      ins.push_back(t < 0 ? nullptr : &s.tensors[t]);
      if (source < 0 && t >= 0 && g.tensors[t].variable_dim == 0) source = t;
    }
    std::vector<TensorData*> outs;
    for (int t : n.outputs) outs.push_back(&s.tensors[t]);
    s.node_inputs.push_back(std::move(ins));
    s.node_outputs.push_back(std::move(outs));
    s.variable_source.push_back(source);
  }
}

Session::~Session() = default;

float* Session::input_data(const std::string& name) {
  int t = impl_->tensor_index(name, "input");
  const Graph& g = impl_->state->graph;
  bool is_input = false;
  for (int i : g.input_tensors) is_input = is_input || i == t;
  if (!is_input) throw Error(g.info.path + ": '" + name + "' is not a graph input");
  return impl_->tensors[t].f32();
}

TensorView Session::input(const std::string& name) const {
  int t = impl_->tensor_index(name, "input");
  const TensorData& d = impl_->tensors[t];
  return {name, d.dtype, d.shape, d.data};
}

void Session::set_input(const std::string& name, const float* data, size_t count) {
  float* dst = input_data(name);
  int t = impl_->tensor_index(name, "input");
  size_t want = static_cast<size_t>(impl_->state->graph.tensors[t].num_elements());
  if (count != want)
    throw Error(impl_->state->graph.info.path + ": input '" + name + "' takes " +
                std::to_string(want) + " values " +
                shape_to_string(impl_->state->graph.tensors[t].shape) + ", got " +
                std::to_string(count));
  std::memcpy(dst, data, count * sizeof(float));
}

void Session::run(std::vector<NodeProfile>* profile) {
  Impl& s = *impl_;
  const Graph& g = s.state->graph;
  using clock = std::chrono::steady_clock;
  const auto run_start = clock::now();
  ThreadPoolScope threads(*s.pool);
  if (profile) profile->clear();
  for (size_t i = 0; i < g.nodes.size(); ++i) {
    const Node& n = g.nodes[i];
    // Outputs with a variable leading dim start with the count of the input they follow.
    for (size_t k = 0; k < n.outputs.size(); ++k) {
      const TensorInfo& t = g.tensors[n.outputs[k]];
      if (t.variable_dim == 0) {
        auto& shape = s.tensors[n.outputs[k]].shape;
        shape = t.shape;
        if (s.variable_source[i] >= 0) shape[0] = s.tensors[s.variable_source[i]].shape[0];
      }
    }
    const auto start = profile ? clock::now() : clock::time_point{};
    s.state->kernels[i]->run(s.ctx, s.node_inputs[i], s.node_outputs[i]);
    if (profile) {
      const auto end = clock::now();
      NodeProfile p;
      p.name = n.name;
      p.op = op_type_name(n.op);
      p.output_shape = shape_to_string(s.tensors[n.outputs[0]].shape);
      p.start_ms = std::chrono::duration<double, std::milli>(start - run_start).count();
      p.ms = std::chrono::duration<double, std::milli>(end - start).count();
      p.flops = s.state->node_flops[i];
      double bytes = 0;
      for (const TensorData* in : s.node_inputs[i])
        if (in) bytes += static_cast<double>(in->num_elements()) * dtype_size(in->dtype);
      for (const TensorData* out : s.node_outputs[i])
        bytes += static_cast<double>(out->num_elements()) * dtype_size(out->dtype);
      p.bytes = bytes;
      profile->push_back(std::move(p));
    }
  }
}

TensorView Session::output(const std::string& name) const {
  const Graph& g = impl_->state->graph;
  int t = impl_->tensor_index(name, "output");
  bool is_output = false;
  for (int o : g.output_tensors) is_output = is_output || o == t;
  if (!is_output) throw Error(g.info.path + ": '" + name + "' is not a graph output");
  const TensorData& d = impl_->tensors[t];
  return {name, d.dtype, d.shape, d.data};
}

}  // namespace mopt
