// Pictures and per-frame JSON of a camera result (docs/run.md): the colour overlay with track ids
// and class names, and the segments JSON.
#pragma once

#include <array>
#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "mopt/panoptic.h"

namespace mopt::run {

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

}  // namespace mopt::run
