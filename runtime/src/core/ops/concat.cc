// Concat of any number of inputs along one axis (default -1 = channels); f32 or i32.
#include "kernels/cpu/concat.h"

#include <memory>
#include <string>

#include "core/ops/op_table.h"
#include "kernels/reference/concat.h"
#include "mopt/error.h"

namespace mopt {
namespace {

int normalized_axis(const Node& node, size_t rank) {
  int axis = std::get<ConcatAttrs>(node.attrs).axis;
  const int r = static_cast<int>(rank);
  if (axis < -r || axis >= r)
    throw Error("axis " + std::to_string(axis) + " is out of range for rank " + std::to_string(r));
  return axis < 0 ? axis + r : axis;
}

std::vector<TensorDesc> infer_concat(const Node& node, const Graph&,
                                     const std::vector<const TensorDesc*>& inputs) {
  if (inputs.empty()) throw Error("expects at least 1 input");
  for (size_t k = 0; k < inputs.size(); ++k)
    if (inputs[k] == nullptr) throw Error("input " + std::to_string(k) + " is absent");
  const TensorDesc& first = *inputs[0];
  if (first.dtype != DType::F32 && first.dtype != DType::I32)
    throw Error(std::string("inputs must be f32 or i32, got ") + dtype_name(first.dtype));
  if (first.shape.empty()) throw Error("inputs must have rank >= 1");
  const int axis = normalized_axis(node, first.shape.size());
  if (first.variable_dim == axis) throw Error("cannot concatenate along the variable dimension");
  TensorDesc out = first;
  for (size_t k = 1; k < inputs.size(); ++k) {
    const TensorDesc& in = *inputs[k];
    const std::string which = "input " + std::to_string(k);
    if (in.dtype != first.dtype)
      throw Error(which + " has dtype " + dtype_name(in.dtype) + ", input 0 " +
                  dtype_name(first.dtype));
    if (in.variable_dim != first.variable_dim)
      throw Error(which + " has a different variable dimension than input 0");
    bool same = in.shape.size() == first.shape.size();
    for (size_t d = 0; same && d < in.shape.size(); ++d)
      if (static_cast<int>(d) != axis && in.shape[d] != first.shape[d]) same = false;
    if (!same)
      throw Error(which + " has shape " + shape_to_string(in.shape) +
                  ", incompatible with input 0 " + shape_to_string(first.shape) + " for axis " +
                  std::to_string(axis));
    if (__builtin_add_overflow(out.shape[axis], in.shape[axis], &out.shape[axis]))
      throw Error("output size overflows");
  }
  int64_t count = 1;
  for (int64_t d : out.shape)
    if (__builtin_mul_overflow(count, d, &count)) throw Error("output size overflows");
  return {out};
}

double flops_concat(const Node&, const Graph&) { return 0; }

class ConcatKernel : public OpKernel {
 public:
  ConcatKernel(int axis, const KernelConfig& config) : axis_(axis), config_(config) {}
  void run(const RunContext& ctx, const std::vector<const TensorData*>& inputs,
           const std::vector<TensorData*>& outputs) const override {
    const TensorData& first = *inputs[0];
    kernels::reference::ConcatParams p;
    p.num_inputs = static_cast<int>(inputs.size());
    p.element_size = dtype_size(first.dtype);
    for (int d = 0; d < axis_; ++d) p.outer *= first.shape[d];
    for (size_t d = axis_ + 1; d < first.shape.size(); ++d) p.inner *= first.shape[d];
    // Fixed-size storage for the common case keeps run() free of allocation.
    constexpr int kInline = 16;
    const void* ptr_inline[kInline];
    int64_t size_inline[kInline];
    std::vector<const void*> ptr_heap;
    std::vector<int64_t> size_heap;
    const void** ptrs = ptr_inline;
    int64_t* sizes = size_inline;
    if (p.num_inputs > kInline) {
      ptr_heap.resize(p.num_inputs), size_heap.resize(p.num_inputs);
      ptrs = ptr_heap.data(), sizes = size_heap.data();
    }
    int64_t total = 0;
    for (int k = 0; k < p.num_inputs; ++k) {
      ptrs[k] = inputs[k]->data;
      sizes[k] = inputs[k]->shape[axis_];
      total += sizes[k];
    }
    TensorData& y = *outputs[0];
    y.shape = first.shape;
    y.shape[axis_] = total;
    run_variant(
        config_, [&] { kernels::reference::concat(p, ptrs, sizes, y.data); },
        [&](kernels::Isa) { kernels::cpu::concat(p, ptrs, sizes, y.data, ctx.num_threads); });
  }

 private:
  int axis_;
  KernelConfig config_;
};

std::unique_ptr<OpKernel> create_concat(const Node& node, const Graph& graph,
                                        const KernelConfig& config) {
  int axis = normalized_axis(node, graph.tensors[node.inputs[0]].shape.size());
  return std::make_unique<ConcatKernel>(axis, config);
}

const OpDef kConcat{OpType::Concat, infer_concat, flops_concat, create_concat, -1};

}  // namespace

void register_ops_concat(OpTable& table) { table.add(kConcat); }

}  // namespace mopt
