#include "io/semantickitti.h"

#include <cstring>
#include <map>

#include "mopt/error.h"
#include "mopt/panoptic.h"

namespace mopt::io {

int semantickitti_raw_id(const std::string& name) {
  // semantic-kitti.yaml's learning_map_inv, by class name.
  static const std::map<std::string, int> ids = {
      {"car", 10},           {"bicycle", 11}, {"motorcycle", 15},  {"truck", 18},
      {"other-vehicle", 20}, {"person", 30},  {"bicyclist", 31},   {"motorcyclist", 32},
      {"road", 40},          {"parking", 44}, {"sidewalk", 48},    {"other-ground", 49},
      {"building", 50},      {"fence", 51},   {"vegetation", 70},  {"trunk", 71},
      {"terrain", 72},       {"pole", 80},    {"traffic-sign", 81}};
  const auto it = ids.find(name);
  return it == ids.end() ? -1 : it->second;
}

std::vector<uint16_t> semantickitti_raw_ids(const std::vector<std::string>& class_names) {
  std::vector<uint16_t> out;
  for (const auto& n : class_names) {
    const int id = semantickitti_raw_id(n);
    if (id < 0)
      throw Error("class '" + n +
                  "' has no SemanticKITTI id (a .label needs the SemanticKITTI "
                  "class names: car, road, ...)");
    out.push_back(static_cast<uint16_t>(id));
  }
  return out;
}

std::string encode_semantickitti_label(const std::vector<uint8_t>& point_class,
                                       const std::vector<int32_t>& point_track,
                                       const std::vector<uint16_t>& raw_ids,
                                       const std::string& where) {
  if (point_class.size() != point_track.size())
    throw Error(where + ": class and track lists differ in length");
  std::string bytes(point_class.size() * 4, '\0');
  for (size_t i = 0; i < point_class.size(); ++i) {
    const uint8_t c = point_class[i];
    uint32_t raw = 0;
    if (c != kVoidClass) {
      if (c >= raw_ids.size())
        throw Error(where + ": point " + std::to_string(i) + " has class " + std::to_string(c) +
                    " without a SemanticKITTI id");
      raw = raw_ids[c];
    }
    const int32_t t = point_track[i];
    if (t < 0 || t > 0xFFFF)
      throw Error(where + ": track id " + std::to_string(t) +
                  " does not fit the 16 bits of a .label");
    const uint32_t v = (static_cast<uint32_t>(t) << 16) | raw;
    std::memcpy(&bytes[i * 4], &v, 4);
  }
  return bytes;
}

}  // namespace mopt::io
