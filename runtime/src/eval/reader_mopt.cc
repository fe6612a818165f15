// mopt's panoptic label PNG (16-bit, class*1000 + track, 65535 void): list and read.
#include <filesystem>
#include <opencv2/imgcodecs.hpp>

#include "eval/readers.h"
#include "eval/readers_internal.h"
#include "io/image_file.h"
#include "mopt/error.h"

namespace mopt::eval {

using namespace detail;

std::vector<FrameRef> detail::list_mopt(const std::string& root, const fs::path& rootp) {
  std::vector<FrameRef> refs;
  for (const auto& p : files_with(root, ".png", {"overlay", "segments", "kitti-mots"}))
    refs.push_back({seq_for(rootp, p), frame_number(p.string()), p.string(), ""});
  return refs;
}

PanopticFrame read_mopt_png(const std::string& path) {
  const cv::Mat m = imread_checked(path, cv::IMREAD_UNCHANGED);
  if (m.type() != CV_16UC1)
    throw Error(path + ": expected a 16-bit single-channel mopt label PNG (class*1000+track)");
  PanopticFrame f;
  f.class_map.create(m.size(), CV_8UC1);
  f.track_map.create(m.size(), CV_32SC1);
  bool bad = false;
  for (int y = 0; y < m.rows; ++y) {
    const uint16_t* s = m.ptr<uint16_t>(y);
    uint8_t* c = f.class_map.ptr<uint8_t>(y);
    int32_t* t = f.track_map.ptr<int32_t>(y);
    for (int x = 0; x < m.cols; ++x) {
      const uint32_t v = s[x];
      if (v == 65535) {
        c[x] = kVoidClass;
        t[x] = 0;
      } else {
        const uint32_t cls = v / 1000;
        bad |= cls >= kVoidClass;
        c[x] = static_cast<uint8_t>(cls);
        t[x] = static_cast<int32_t>(v % 1000);
      }
    }
  }
  if (bad) throw Error(path + ": label value with class id >= 255 (only 65535 may mark void)");
  return f;
}

}  // namespace mopt::eval
