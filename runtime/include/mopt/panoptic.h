// A panoptic-tracking result for one frame: what Pipeline::step returns and what the writers and
// eval read.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

namespace mopt {

// Class id 255 marks void in class maps.
constexpr uint8_t kVoidClass = 255;

struct Segment {
  int class_id = 0;  // semantic class (stuff classes first, then things)
  int track_id = 0;  // 0 for stuff; >= 1 for things, unique within a sequence
  bool is_thing = false;
  float score = 1.0f;  // detection score for things, 1 for stuff
  cv::Rect2f box;  // detection box (things) or bounding box of the pixels (stuff), in image pixels
  int64_t area = 0;  // pixels in the final frame
};

struct PanopticFrame {
  cv::Mat class_map;  // CV_8UC1, H x W: class id per pixel, kVoidClass for void
  cv::Mat track_map;  // CV_32SC1, H x W: track id per 'thing' pixel, 0 elsewhere
  std::vector<Segment> segments;
};

}  // namespace mopt
