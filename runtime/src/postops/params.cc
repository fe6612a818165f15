// Post-op parameters from the graph metadata, and user overrides of them.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "mopt/error.h"
#include "mopt/postops.h"

namespace mopt {
namespace {

std::string strip_prefix(const std::string& key) {
  const std::string prefix = "postops.";
  return key.compare(0, prefix.size(), prefix) == 0 ? key.substr(prefix.size()) : key;
}

void require(bool ok, const std::string& key, double value, const char* what) {
  if (!ok) {
    throw Error("post-op parameter '" + key + "' = " + std::to_string(value) + ": " + what);
  }
}

bool in_range(const PostopsParamInfo& p, double v) {
  if (p.integer && std::floor(v) != v) return false;
  if (p.flag) return v == 0 || v == 1;
  if (p.odd && static_cast<int64_t>(v) % 2 != 1) return false;
  return (p.min_exclusive ? v > p.min : v >= p.min) && v <= p.max;
}

// The one list of post-op parameters: key, kind, range and where it goes. Its order is the order
// of the messages and of `mopt run --help`.
struct ParamSetter {
  PostopsParamInfo info;
  void (*set)(PostopsParams&, double);
};

const std::vector<ParamSetter>& param_table() {
  constexpr double kBig = 1e9;
  static const std::vector<ParamSetter> table = {
      {{"u_s", "tracker: a detection's score threshold for a track id", -kBig, kBig},
       [](PostopsParams& p, double v) { p.tracker.u_s = static_cast<float>(v); }},
      {{"u_p", "fusion: a detection's score threshold", -kBig, kBig},
       [](PostopsParams& p, double v) { p.fusion.u_p = static_cast<float>(v); }},
      {{"u_a", "fusion: the smallest stuff area, pixels (points)", 0, kBig, false, true},
       [](PostopsParams& p, double v) { p.fusion.min_stuff_area = static_cast<int>(v); }},
      {{"overlap_thr", "fusion: the overlap over which a mask is dropped", 0, 1},
       [](PostopsParams& p, double v) { p.fusion.overlap_thr = static_cast<float>(v); }},
      {{"mask_logit_scale", "fusion: the scale of the mask logits", 0, kBig, true},
       [](PostopsParams& p, double v) { p.fusion.mask_logit_scale = static_cast<float>(v); }},
      {{"n_t", "tracker: N_T, the frames a track is kept for matching", 1, kBig, false, true},
       [](PostopsParams& p, double v) { p.tracker.window = static_cast<int>(v); }},
      {{"distance_gate", "tracker: the largest embedding distance of a match (0: none)", -kBig,
        kBig},
       [](PostopsParams& p, double v) { p.tracker.distance_gate = static_cast<float>(v); }},
      {{"min_iou", "mask-IoU tracker: the smallest IoU of a match", 0, 1},
       [](PostopsParams& p, double v) { p.tracker.min_iou = static_cast<float>(v); }},
      {{"box_iou_weight", "tracker: the weight of 1 - box IoU in the match cost", 0, kBig},
       [](PostopsParams& p, double v) { p.tracker.box_iou_weight = static_cast<float>(v); }},
      {{"window_exact", "tracker: N_T spans t-1..t-N_T exactly (0 or 1)", 0, 1, false, true, true},
       [](PostopsParams& p, double v) { p.tracker.window_exact = v == 1; }},
      {{"associate_before_fusion", "tracker: ids before fusion, as in the paper (0 or 1)", 0, 1,
        false, true, true},
       [](PostopsParams& p, double v) { p.tracker.associate_before_fusion = v == 1; }},
      {{"knn_k", "LiDAR kNN: neighbours that vote", 1, 225, false, true},
       [](PostopsParams& p, double v) { p.knn.k = static_cast<int>(v); }},
      {{"knn_window", "LiDAR kNN: the odd side of the window searched", 1, 15, false, true, false,
        true},
       [](PostopsParams& p, double v) { p.knn.window = static_cast<int>(v); }},
      {{"knn_sigma", "LiDAR kNN: the Gaussian's sigma", 0, kBig, true},
       [](PostopsParams& p, double v) { p.knn.sigma = static_cast<float>(v); }},
      {{"knn_cutoff", "LiDAR kNN: metres farther than which a neighbour does not vote", 0, kBig},
       [](PostopsParams& p, double v) { p.knn.cutoff = static_cast<float>(v); }},
  };
  return table;
}

const ParamSetter* find_param(const std::string& key) {
  for (const auto& p : param_table())
    if (key == p.info.key) return &p;
  return nullptr;
}

std::string range_text(const PostopsParamInfo& p) {
  if (p.flag) return "must be 0 or 1";
  auto num = [](double v) {
    char buf[32];
    std::snprintf(buf, sizeof(buf), "%g", v);
    return std::string(buf);
  };
  std::string t = p.odd ? "must be odd, an integer" : p.integer ? "must be an integer" : "must be";
  const bool has_min = p.min > -1e9, has_max = p.max < 1e9;
  if (has_min && has_max)
    return t + " in " + (p.min_exclusive ? "(" : "[") + num(p.min) + ", " + num(p.max) + "]";
  if (has_min) return t + (p.min_exclusive ? " > " : " >= ") + num(p.min);
  return p.integer ? t : "must be finite";
}

}  // namespace

const std::vector<PostopsParamInfo>& postops_param_info() {
  static const std::vector<PostopsParamInfo> info = [] {
    std::vector<PostopsParamInfo> v;
    for (const auto& p : param_table()) v.push_back(p.info);
    return v;
  }();
  return info;
}

std::string postops_param_keys() {
  std::string keys;
  for (const auto& p : param_table()) keys += (keys.empty() ? "" : ", ") + std::string(p.info.key);
  return keys;
}

void set_postops_param(PostopsParams& params, const std::string& raw_key, double value) {
  const std::string key = strip_prefix(raw_key);
  require(std::isfinite(value), raw_key, value, "must be finite");
  const ParamSetter* p = find_param(key);
  if (!p)
    throw Error("unknown post-op parameter '" + raw_key + "' (known: " + postops_param_keys() +
                ")");
  require(in_range(p->info, value), raw_key, value, range_text(p->info).c_str());
  p->set(params, value);
}

void apply_postops_params(PostopsParams& params, const std::map<std::string, double>& values) {
  for (const auto& [key, value] : values) {
    const bool prefixed = key.compare(0, 8, "postops.") == 0;
    if (prefixed || find_param(key)) set_postops_param(params, key, value);
  }
}

void apply_postops_override(PostopsParams& params, const std::string& kv) {
  const auto eq = kv.find('=');
  if (eq == std::string::npos || eq == 0) {
    throw Error("post-op override '" + kv + "': expected key=value");
  }
  const std::string value_text = kv.substr(eq + 1);
  char* end = nullptr;
  const double value = std::strtod(value_text.c_str(), &end);
  if (value_text.empty() || end != value_text.c_str() + value_text.size()) {
    throw Error("post-op override '" + kv + "': '" + value_text + "' is not a number");
  }
  set_postops_param(params, kv.substr(0, eq), value);
}

void apply_postops_preset(PostopsParams& params, const std::string& preset, bool lidar) {
  if (preset.empty()) return;
  if (preset != "paper") throw Error("unknown post-op preset '" + preset + "' (known: paper)");
  // The paper's section on inference: u_s 0.5 and N_T 3 for track ids, u_p 0.5 and u_a 375
  // (Virtual KITTI 2) or 32 (SemanticKITTI) for the fusion; ids attached to the segments before
  // the fusion filters them; association on embedding distances only.
  params.tracker.u_s = 0.5f;
  params.tracker.window = 3;
  params.tracker.window_exact = true;
  params.tracker.associate_before_fusion = true;
  params.tracker.box_iou_weight = 0.0f;
  params.tracker.distance_gate = 0.0f;
  params.fusion.u_p = 0.5f;
  params.fusion.min_stuff_area = lidar ? 32 : 375;
}

}  // namespace mopt
