// SemanticKITTI .label output: uint32 per point, lower 16 bits the raw SemanticKITTI semantic id
// (the inverse of the learning map: car -> 10, road -> 40, ...), upper 16 bits the track id (0 for
// stuff), void -> 0 ("unlabeled"). semantic-kitti-api and `mopt eval` read it as the dataset.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace mopt::io {

// The raw id of a SemanticKITTI class name ("car" -> 10, "traffic-sign" -> 81), or -1.
int semantickitti_raw_id(const std::string& class_name);
// The raw id of every class; throws mopt::Error naming a class SemanticKITTI does not have.
std::vector<uint16_t> semantickitti_raw_ids(const std::vector<std::string>& class_names);

// The .label bytes of one scan (4 per point). Throws mopt::Error naming `where` for a track id
// that does not fit 16 bits or a class id without a raw id.
std::string encode_semantickitti_label(const std::vector<uint8_t>& point_class,
                                       const std::vector<int32_t>& point_track,
                                       const std::vector<uint16_t>& raw_ids,
                                       const std::string& where);

}  // namespace mopt::io
