#include "core/graph/graph.h"

#include <limits>

#include "mopt/error.h"

namespace mopt {

size_t dtype_size(DType dtype) {
  switch (dtype) {
    case DType::F32:
      return 4;
    case DType::BF16:
      return 2;
    case DType::I8:
      return 1;
    case DType::I32:
      return 4;
  }
  return 0;
}

const char* dtype_name(DType dtype) {
  switch (dtype) {
    case DType::F32:
      return "f32";
    case DType::BF16:
      return "bf16";
    case DType::I8:
      return "i8";
    case DType::I32:
      return "i32";
  }
  return "unknown";
}

std::string shape_to_string(const std::vector<int64_t>& shape) {
  std::string s = "[";
  for (size_t i = 0; i < shape.size(); ++i) {
    if (i) s += ",";
    s += std::to_string(shape[i]);
  }
  return s + "]";
}

int64_t TensorInfo::num_elements() const {
  int64_t n = 1;
  for (int64_t d : shape) n *= d;
  return n;
}

size_t TensorInfo::num_bytes() const {
  return static_cast<size_t>(num_elements()) * dtype_size(dtype);
}

int Graph::add_constant(const std::string& name, std::vector<int64_t> shape,
                        std::vector<float> values) {
  TensorInfo t;
  t.name = name;
  t.dtype = DType::F32;
  t.shape = std::move(shape);
  if (static_cast<int64_t>(values.size()) != t.num_elements())
    throw Error("constant '" + name + "': " + std::to_string(values.size()) + " values for shape " +
                shape_to_string(t.shape));
  t.owned = std::make_shared<std::vector<float>>(std::move(values));
  if (t.owned->empty()) t.owned->push_back(0.f);
  t.data = t.owned->data();
  tensors.push_back(std::move(t));
  return static_cast<int>(tensors.size()) - 1;
}

int Graph::find_tensor(const std::string& name) const {
  for (size_t i = 0; i < tensors.size(); ++i)
    if (tensors[i].name == name) return static_cast<int>(i);
  return -1;
}

std::string Graph::describe(const Node& node) const {
  return "node '" + node.name + "' (" + op_type_name(node.op) + ")";
}

std::vector<int> Graph::consumer_counts() const {
  std::vector<int> counts(tensors.size(), 0);
  for (const auto& n : nodes)
    for (int i : n.inputs)
      if (i >= 0) counts[i]++;
  for (int o : output_tensors) counts[o]++;
  return counts;
}

int ModelInfo::num_stuff() const {
  int n = 0;
  for (const auto& c : classes) n += c.is_thing ? 0 : 1;
  return n;
}

int ModelInfo::num_thing() const {
  int n = 0;
  for (const auto& c : classes) n += c.is_thing ? 1 : 0;
  return n;
}

double ModelInfo::param_or(const std::string& key, double fallback) const {
  auto it = params.find(key);
  if (it == params.end()) return fallback;
  if (auto* d = std::get_if<double>(&it->second)) return *d;
  if (auto* i = std::get_if<int64_t>(&it->second)) return static_cast<double>(*i);
  return fallback;
}

}  // namespace mopt
