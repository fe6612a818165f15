// Output writers of `mopt run` (formats in docs/run.md). Every file goes through
// util::write_file_atomic (unique temporary, fsync, rename), so a reader never sees half a file.
#pragma once

#include <array>
#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "mopt/panoptic.h"
#include "util/atomic_file.h"

namespace mopt::io {

// util::write_file_atomic (the one implementation; its rules for symlinks and devices apply).
inline void write_file_atomic(const std::string& path, const std::string& bytes) {
  util::write_file_atomic(path, bytes);
}
// Encodes with cv::imencode (by the extension of `path`) and writes atomically.
void write_image_atomic(const std::string& path, const cv::Mat& image,
                        const std::vector<int>& params = {});
// Throws mopt::Error when `dir` cannot be created or a file cannot be written in it.
void check_writable_dir(const std::string& dir);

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

// A distinct, stable BGR colour per track id (golden-ratio hues; the same id always gets the same
// colour).
cv::Scalar track_color(int track_id);
// Colour overlay: alpha-blends the class colour (stuff) or the track colour (things) over `bgr`
// and draws each thing's label, "<track id> <class name>" (the id alone without `class_names`),
// centred on the centroid of its pixels and moved inside the image where it would cross the
// border. `class_rgb[c]` = RGB of class c. `bgr` must be the frame's size.
cv::Mat render_overlay(const cv::Mat& bgr, const PanopticFrame& frame,
                       const std::vector<std::array<uint8_t, 3>>& class_rgb, double alpha = 0.5,
                       const std::vector<std::string>& class_names = {});

struct SegmentsInfo {
  int64_t frame = 0;
  std::string source;
  std::vector<std::string> class_names;  // by class id
};
// JSON: {"frame", "source", "height", "width", "segments": [{"id" (its value in the label PNG),
// "class_id", "class", "track_id", "is_thing", "score", "box": [x1, y1, x2, y2], "area"}]}.
std::string segments_json(const PanopticFrame& frame, const SegmentsInfo& info);

}  // namespace mopt::io
