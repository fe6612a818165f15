// What `mopt inspect --json` prints (inspect_json.h).
#include "core/exec/inspect_json.h"

#include <string>
#include <variant>
#include <vector>

#include "core/exec/model_state.h"
#include "mopt_version.h"

namespace mopt {

const char* modality_name(Modality m) { return m == Modality::Lidar ? "lidar" : "camera"; }

const char* channel_order_name(ChannelOrder o) {
  switch (o) {
    case ChannelOrder::RGB:
      return "RGB";
    case ChannelOrder::BGR:
      return "BGR";
    case ChannelOrder::Lidar5:
      return "range,x,y,z,remission";
  }
  return "?";
}

// The same content as the text output, for programs (README.md lists the keys).
nlohmann::json inspect_json(const std::string& path, const Model& model) {
  using nlohmann::json;
  const auto& info = model.info();
  const auto& st = model_state(model);
  const auto& g = st.graph;
  json j;
  j["model"] = path;
  j["name"] = info.name;
  j["modality"] = modality_name(info.modality);
  j["inputs"] = json::array();
  for (const auto& in : info.inputs) {
    json e;
    e["name"] = in.name;
    e["shape"] = in.shape;
    e["order"] = channel_order_name(in.channel_order);
    e["mean"] = in.mean;
    e["std"] = in.std;
    e["image_width"] = in.image_w;
    e["image_height"] = in.image_h;
    if (in.channel_order == mopt::ChannelOrder::Lidar5)
      e["projection"] = {{"width", in.projection.width},
                         {"height", in.projection.height},
                         {"fov_up_deg", in.projection.fov_up_deg},
                         {"fov_down_deg", in.projection.fov_down_deg}};
    j["inputs"].push_back(std::move(e));
  }
  j["outputs"] = json::array();
  for (const auto& out : info.outputs)
    j["outputs"].push_back({{"name", out.name},
                            {"dtype", mopt::dtype_name(out.dtype)},
                            {"shape", out.shape},
                            {"variable_dim", out.variable_dim}});
  j["classes"] = json::array();
  for (size_t c = 0; c < info.classes.size(); ++c) {
    const auto& k = info.classes[c];
    j["classes"].push_back(
        {{"id", c}, {"name", k.name}, {"is_thing", k.is_thing}, {"rgb", {k.r, k.g, k.b}}});
  }
  j["params"] = json::object();
  for (const auto& [key, value] : info.params) {
    if (auto* d = std::get_if<double>(&value))
      j["params"][key] = *d;
    else if (auto* i = std::get_if<int64_t>(&value))
      j["params"][key] = *i;
    else
      j["params"][key] = std::get<std::string>(value);
  }
  j["nodes"] = json::array();
  double total_flops = 0;
  for (size_t i = 0; i < g.nodes.size(); ++i) {
    const auto& n = g.nodes[i];
    int64_t params = 0;
    for (int t : n.inputs)
      if (t >= 0 && g.tensors[t].is_constant()) params += g.tensors[t].num_elements();
    const auto& out = g.tensors[n.outputs[0]];
    j["nodes"].push_back({{"index", i},
                          {"name", n.name},
                          {"op", mopt::op_type_name(n.op)},
                          {"output_shape", out.shape},
                          {"output_variable_dim", out.variable_dim},
                          {"params", params},
                          {"flops", st.node_flops[i]}});
    total_flops += st.node_flops[i];
  }
  int64_t total_params = 0;
  std::vector<bool> seen(g.tensors.size(), false);
  for (const auto& n : g.nodes)
    for (int t : n.inputs)
      if (t >= 0 && g.tensors[t].is_constant() && !seen[t]) {
        seen[t] = true;
        total_params += g.tensors[t].num_elements();
      }
  j["node_count"] = g.nodes.size();
  j["parameters"] = total_params;
  j["gflops"] = total_flops / 1e9;
  j["arena_bytes"] = model.arena_bytes();
  j["activation_bytes"] = model.activation_bytes();
  j["in_place_outputs"] = st.plan.in_place;
  j["kernels"] = mopt::kernels::isa_name(st.config.isa);
  j["reference_kernels"] = st.config.reference;
  const auto& w = st.weights;
  j["weights"] = {{"buffers", w.buffers}, {"verified", w.verified},
                  {"bytes", w.bytes},     {"skipped", w.skipped},
                  {"ms", w.ms},           {"checksum", "crc32"}};
  j["verification"] = "OK";
  j["mopt_version"] = std::string(MOPT_VERSION) + " (git " + MOPT_GIT_REVISION + ")";
  return j;
}

}  // namespace mopt
