// What `mopt inspect --json MODEL` prints, as one JSON object (README.md lists the keys). Shared by
// the command and the Python module (python/), so both give the same content.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "mopt/model.h"

namespace mopt {

// `path` is reported as the "model" key.
nlohmann::json inspect_json(const std::string& path, const Model& model);

}  // namespace mopt
