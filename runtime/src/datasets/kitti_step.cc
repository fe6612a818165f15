// KITTI-STEP panoptic maps (the STEP benchmark's KITTI part): one 8-bit RGB PNG per frame,
// R = semantic id (the 19 Cityscapes train ids, 255 void), G * 256 + B = instance id (0 for stuff
// and for things without an instance). Laid out as panoptic_maps/<split>/<sequence>/<frame>.png,
// with the images in images/<split>/<sequence>/<frame>.png.
#include <filesystem>
#include <opencv2/imgcodecs.hpp>

#include "datasets/listing.h"
#include "datasets/readers.h"
#include "mopt/error.h"

namespace mopt::datasets {

using namespace detail;

std::vector<FrameRef> detail::list_kitti_step(const std::string& root, const fs::path& rootp) {
  // The dataset's root: its panoptic maps, not its images.
  const fs::path maps = fs::path(root) / "panoptic_maps";
  std::error_code ec;
  const bool is_root = fs::is_directory(maps, ec);
  const std::string dir = is_root ? maps.string() : root;
  const fs::path dirp = is_root ? normal_root(dir) : rootp;
  std::vector<FrameRef> refs;
  for (const auto& p : files_with(dir, ".png"))
    refs.push_back({seq_for(dirp, p), frame_number(p.string()), p.string(), ""});
  return refs;
}

PanopticFrame read_kitti_step_png(const std::string& path, const ClassSet& classes,
                                  bool ground_truth) {
  const cv::Mat m = imread_checked(path, cv::IMREAD_UNCHANGED);
  if (m.type() != CV_8UC3)
    throw Error(path +
                ": expected an 8-bit RGB KITTI-STEP panoptic map (R semantic, G*256+B "
                "instance)");
  PanopticFrame f;
  f.class_map.create(m.size(), CV_8UC1);
  f.track_map.create(m.size(), CV_32SC1);
  int bad = -1;
  for (int y = 0; y < m.rows; ++y) {
    const cv::Vec3b* s = m.ptr<cv::Vec3b>(y);  // OpenCV's order: B, G, R
    uint8_t* c = f.class_map.ptr<uint8_t>(y);
    int32_t* t = f.track_map.ptr<int32_t>(y);
    for (int x = 0; x < m.cols; ++x) {
      const int semantic = s[x][2], instance = s[x][1] * 256 + s[x][0];
      if (semantic == kVoidClass) {
        c[x] = kVoidClass;
        t[x] = 0;
        continue;
      }
      if (semantic >= classes.size()) bad = semantic;
      const bool thing = semantic < classes.size() && classes.is_thing(semantic);
      c[x] = static_cast<uint8_t>(semantic);
      // Ground-truth tracks are (class, instance), so that one instance id in two classes stays
      // two objects; predictions keep their ids as written.
      t[x] = !thing || instance == 0 ? 0 : ground_truth ? (semantic << 16) | instance : instance;
    }
  }
  if (bad >= 0)
    throw Error(path + ": semantic id " + std::to_string(bad) + " is not a class of '" +
                classes.name() + "' (0.." + std::to_string(classes.size() - 1) + ", 255 void)");
  return f;
}

}  // namespace mopt::datasets
