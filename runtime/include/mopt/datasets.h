// Writers of the label formats mopt reads and writes (docs/run.md, docs/lidar.md): mopt's panoptic
// label PNG, KITTI-MOTS (PNG and txt) and SemanticKITTI .label files. `mopt run` writes its labels
// through these, and `mopt eval` reads the same formats back.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "mopt/panoptic.h"

namespace mopt::datasets {

// Throws mopt::Error naming `where` unless the class map is CV_8UC1 and the track map CV_32SC1 of
// the same size.
void check_panoptic_frame(const PanopticFrame& frame, const std::string& where);

// mopt's panoptic label: CV_16UC1, class_id * 1000 + track_id (0 for stuff), 65535 = void.
// Throws mopt::Error (naming `where`) for a track id >= 1000 or a class id >= 65.
cv::Mat encode_mopt_label(const PanopticFrame& frame, const std::string& where = "frame");

// KITTI-MOTS class of each of our classes: 0 for stuff; things: "car" -> 1, "pedestrian" or
// "person" -> 2, other things 3, 4, ... in class order.
std::vector<int> kitti_mots_classes(const std::vector<std::string>& names,
                                    const std::vector<bool>& is_thing);
// KITTI-MOTS PNG: CV_16UC1, kitti_class * 1000 + track_id on thing pixels, 0 elsewhere (void too).
cv::Mat encode_kitti_mots_png(const PanopticFrame& frame, const std::vector<int>& kitti_class,
                              const std::string& where = "frame");
// KITTI-MOTS txt: one line "frame obj_id class_id height width rle" per tracked thing segment of
// `frame` (obj_id = kitti_class * 1000 + track id), each ending in '\n'.
std::string kitti_mots_txt_lines(const PanopticFrame& frame, int64_t frame_number,
                                 const std::vector<int>& kitti_class);

// SemanticKITTI .label: uint32 per point, lower 16 bits the raw SemanticKITTI semantic id (the
// inverse of the learning map: car -> 10, road -> 40, ...), upper 16 bits the track id (0 for
// stuff), void -> 0 ("unlabeled").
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

}  // namespace mopt::datasets
