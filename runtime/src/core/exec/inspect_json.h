// What `mopt inspect --json MODEL` prints, as one JSON object (README.md lists the keys). Shared by
// the command and the Python module (runtime/python/), so both give the same content.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "mopt/model.h"

namespace mopt {

// "camera" or "lidar"; "RGB", "BGR" or "range,x,y,z,remission": the names inspect uses.
const char* modality_name(Modality m);
const char* channel_order_name(ChannelOrder o);

// `path` is reported as the "model" key.
nlohmann::json inspect_json(const std::string& path, const Model& model);

}  // namespace mopt
