// Post-op parameters from the graph metadata, and user overrides of them.
#include <cmath>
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

bool known_key(const std::string& k) {
  return k == "u_p" || k == "overlap_thr" || k == "mask_logit_scale" || k == "u_a" || k == "u_s" ||
         k == "n_t" || k == "distance_gate" || k == "min_iou" || k == "box_iou_weight" ||
         k == "window_exact" || k == "associate_before_fusion" || k == "knn_k" ||
         k == "knn_window" || k == "knn_sigma" || k == "knn_cutoff";
}

void require(bool ok, const std::string& key, double value, const char* what) {
  if (!ok) {
    throw Error("post-op parameter '" + key + "' = " + std::to_string(value) + ": " + what);
  }
}

int as_int(const std::string& key, double value, double lo) {
  require(std::floor(value) == value && value >= lo && value <= 1e9, key, value,
          "must be an integer in range");
  return static_cast<int>(value);
}

}  // namespace

void set_postops_param(PostopsParams& params, const std::string& raw_key, double value) {
  const std::string key = strip_prefix(raw_key);
  require(std::isfinite(value), raw_key, value, "must be finite");
  if (key == "u_p") {
    params.fusion.u_p = static_cast<float>(value);
  } else if (key == "overlap_thr") {
    require(value >= 0 && value <= 1, raw_key, value, "must be in [0, 1]");
    params.fusion.overlap_thr = static_cast<float>(value);
  } else if (key == "mask_logit_scale") {
    require(value > 0, raw_key, value, "must be > 0");
    params.fusion.mask_logit_scale = static_cast<float>(value);
  } else if (key == "u_a") {
    params.fusion.min_stuff_area = as_int(raw_key, value, 0);
  } else if (key == "u_s") {
    params.tracker.u_s = static_cast<float>(value);
  } else if (key == "n_t") {
    params.tracker.window = as_int(raw_key, value, 1);
  } else if (key == "distance_gate") {
    params.tracker.distance_gate = static_cast<float>(value);
  } else if (key == "min_iou") {
    require(value >= 0 && value <= 1, raw_key, value, "must be in [0, 1]");
    params.tracker.min_iou = static_cast<float>(value);
  } else if (key == "box_iou_weight") {
    require(value >= 0, raw_key, value, "must be >= 0");
    params.tracker.box_iou_weight = static_cast<float>(value);
  } else if (key == "window_exact" || key == "associate_before_fusion") {
    require(value == 0 || value == 1, raw_key, value, "must be 0 or 1");
    (key == "window_exact" ? params.tracker.window_exact : params.tracker.associate_before_fusion) =
        value == 1;
  } else if (key == "knn_k") {
    params.knn.k = as_int(raw_key, value, 1);
    require(params.knn.k <= 225, raw_key, value, "must be <= 225 (a 15 x 15 window)");
  } else if (key == "knn_window") {
    params.knn.window = as_int(raw_key, value, 1);
    require(params.knn.window % 2 == 1 && params.knn.window <= 15, raw_key, value,
            "must be odd and <= 15");
  } else if (key == "knn_sigma") {
    require(value > 0, raw_key, value, "must be > 0");
    params.knn.sigma = static_cast<float>(value);
  } else if (key == "knn_cutoff") {
    require(value >= 0, raw_key, value, "must be >= 0");
    params.knn.cutoff = static_cast<float>(value);
  } else {
    throw Error(
        "unknown post-op parameter '" + raw_key +
        "' (known: u_p, overlap_thr, mask_logit_scale, u_a, u_s, n_t, distance_gate, min_iou, "
        "box_iou_weight, knn_k, knn_window, knn_sigma, knn_cutoff)");
  }
}

void apply_postops_params(PostopsParams& params, const std::map<std::string, double>& values) {
  for (const auto& [key, value] : values) {
    const bool prefixed = key.compare(0, 8, "postops.") == 0;
    if (prefixed || known_key(key)) set_postops_param(params, key, value);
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
