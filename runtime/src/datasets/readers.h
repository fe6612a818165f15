// Readers for the label formats `mopt eval` compares: mopt's panoptic PNG, Virtual KITTI 2,
// KITTI-MOTS (PNG and txt) and SemanticKITTI .label files; and the pairing of GT and prediction
// frames.
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <string>
#include <unordered_map>
#include <vector>

#include "datasets/classes.h"
#include "mopt/panoptic.h"

namespace mopt::datasets {

enum class Format {
  kMopt,
  kVkitti2,
  kKittiMotsPng,
  kKittiMotsTxt,
  kSemanticKitti,
  kKittiStep,
  kCityscapesVps
};
Format parse_format(const std::string& name);  // mopt, vkitti2, kitti-mots-png, kitti-mots-txt,
                                               // semantickitti, kitti-step
std::string format_name(Format f);

// The format of `root` when none is given: semantickitti if it holds a .label file, else
// `fallback`.
Format detect_format(const std::string& root, Format fallback);

// One frame on disk. `path2` is the instance PNG of Virtual KITTI 2.
struct FrameRef {
  std::string sequence;
  int64_t frame = 0;
  std::string path;
  std::string path2;
};

// The last integer in the file name (without the extension); throws naming the file if there is
// none.
int64_t frame_number(const std::string& path);

// Lists the frames below `root`, sorted by (sequence, frame). Sequence = the folder relative to
// `root` (Virtual KITTI 2: the <scene>/<variation> folder; SemanticKITTI: without a trailing
// labels/ or predictions/), or for files directly in `root` the name up to the first '_'.
// KITTI-MOTS txt: one file per sequence (its stem), frames from its lines. Throws if two files give
// the same (sequence, frame).
std::vector<FrameRef> list_frames(Format format, const std::string& root, int camera = 0);

// mopt's label PNG: 16-bit, value = class*1000 + track, 65535 = void.
PanopticFrame read_mopt_png(const std::string& path);

// Virtual KITTI 2: colour -> class id (void for Undefined), from colors.txt or from the class set.
using ColorMap = std::unordered_map<uint32_t, uint8_t>;  // key = r<<16 | g<<8 | b
ColorMap colors_from_classes(const ClassSet& classes);
ColorMap load_vkitti2_colors(const std::string& colors_txt, const ClassSet& classes);
// classgt (RGB) + instancegt (8-bit palette, 8-bit or 16-bit grey: value = trackID+1, 0 = none).
// Track = trackID+1 on thing pixels; instance ids on stuff pixels are ignored.
PanopticFrame read_vkitti2(const std::string& class_png, const std::string& instance_png,
                           const ColorMap& colors, const ClassSet& classes);
// Reads the index image of a PNG: grey 8/16-bit as is, palette PNGs as palette indices.
cv::Mat read_index_png(const std::string& path);

// KITTI-MOTS PNG: 16-bit, class*1000 + instance, 0 background (class 0), 10000 ignore (void).
// Track = instance + 1 (so that instance 0 is not mistaken for "no track").
PanopticFrame read_kitti_mots_png(const std::string& path);
// KITTI-MOTS txt: "frame obj_id class_id height width rle" per line. Lines are read once and
// grouped by frame; a frame's masks are decoded on demand (thread-safe), so a whole sequence is not
// held decoded.
class KittiMotsTxt {
 public:
  explicit KittiMotsTxt(const std::string& path);
  bool has(int64_t frame) const { return lines_.count(frame) != 0; }
  std::vector<int64_t> frames() const;
  // A frame without lines is all background, of size height x width.
  PanopticFrame frame(int64_t t, int height, int width) const;
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  std::map<int64_t, std::vector<std::pair<int, std::string>>> lines_;  // (line number, text)
};
std::map<int64_t, PanopticFrame> read_kitti_mots_txt(const std::string& path);
// An all-background frame (for txt predictions with no line for a frame).
PanopticFrame empty_kitti_mots_frame(int height, int width);

// SemanticKITTI .label: uint32 per point, semantic = label & 0xFFFF (mapped through `map`),
// instance = label >> 16. The frame is 1 x N.
using LabelMap = std::vector<uint8_t>;  // 65536 entries, raw semantic -> class id or 255
LabelMap builtin_semantickitti_map();   // raw ids -> MOPT ordering
// JSON {"raw": class, ...} or {"learning_map": {...}}; unlisted raw ids are void.
LabelMap load_label_map(const std::string& path);
// At most 2^27 points per file (a scan has ~120k); larger files are refused before reading.
constexpr int64_t kMaxLabelPoints = int64_t{1} << 27;
// `gt_classes` given (ground truth): SemanticKITTI instance ids are unique only within a class, so
// a thing point's track is (class << 16) | instance; instance 0 on a thing (crowd) and stuff/void
// points get track 0. Without it (predictions): track = label >> 16 as written.
PanopticFrame read_semantickitti_label(const std::string& path, const LabelMap& map,
                                       const ClassSet* gt_classes = nullptr);

// KITTI-STEP panoptic map: 8-bit RGB, R = semantic id (255 void), G*256+B = instance id. The
// instance is the track on thing pixels (0 = none); with `ground_truth` the track is
// (class << 16) | instance, as instance ids need not be unique across classes. A semantic id that
// is not a class of `classes` is an error naming the file.
PanopticFrame read_kitti_step_png(const std::string& path, const ClassSet& classes,
                                  bool ground_truth);

// Cityscapes-VPS: the segments of every labelled frame, from panoptic_gt_<split>_city_vps.json
// (FrameRef::path2), read once; frame() decodes a panoptic_video PNG (segment id = R + 256 G +
// 65536 B, 0 void) into classes and tracks: a thing's track is its segment id (the same for an
// object through its video), crowd and stuff segments have none. Errors name the file and the
// segment.
class CityscapesVpsAnnotations {
 public:
  explicit CityscapesVpsAnnotations(const std::string& json_path);
  PanopticFrame read(const std::string& png, const ClassSet& classes) const;

 private:
  struct Segment {
    int64_t id = 0;
    int category = 0;
    bool crowd = false;
  };
  std::string path_;
  std::unordered_map<std::string, std::vector<Segment>> files_;
};

// An all-void frame of the given size (an empty prediction).
PanopticFrame void_frame(int rows, int cols);

}  // namespace mopt::datasets
